"""The cosserat package imports nothing of ours (architecture rule 1) and Numba only in plasticity."""
import pathlib
import subprocess
import sys

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "cosserat"


def test_import_graph():
    code = ("import sys, cosserat, cosserat.material, cosserat.plasticity, cosserat.forms, "
            "cosserat.layer, cosserat.interface, cosserat.output, cosserat.api\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dem', 'bridge'))\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_numba_only_in_plasticity():
    for f in SRC.glob("*.py"):
        text = f.read_text()
        uses = "import numba" in text or "from numba" in text
        assert uses == (f.name == "plasticity.py"), f.name
    text = (SRC / "plasticity.py").read_text()
    assert "fastmath" not in text.replace("no fastmath", "")
    assert text.count("@numba.njit(**JIT)") == text.count("@numba.")      # one flag set
    from dembc_common.jit import JIT

    assert JIT["fastmath"] is False and JIT["cache"] is True
