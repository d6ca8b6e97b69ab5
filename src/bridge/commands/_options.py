"""Shared option parsing of the DEM subcommands: presets, TOML files and --set KEY=VALUE."""
from __future__ import annotations

import re
import tomllib

from dembc_common.validate import ConfigError

MODELS = ("clumps", "spheres")


def parse_value(text: str):
    """A --set value as TOML (numbers, booleans, [lists], "strings"); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def overrides(config_path: str | None, sets: list[str], explicit: dict | None = None) -> dict:
    """Parameters from a TOML file (flat keys, or a [shear]/[triax] table) then --set pairs.

    ``explicit`` maps parameter names to the option that sets them (``{"Rn": "--rn"}``): such
    a key in the file or in --set is refused (one line naming both sources), so a value is
    never silently overridden."""
    out: dict = {}
    source: dict = {}
    if config_path:
        try:
            with open(config_path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise FileNotFoundError(f"config file {config_path} does not exist") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{config_path}: not valid TOML ({exc})") from None
        for key, val in data.items():
            items = val.items() if isinstance(val, dict) else [(key, val)]
            for k, v in items:
                out[k] = v
                source[k] = f"{k} = {v!r} in {config_path}"
    for item in sets or []:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        key, val = item.split("=", 1)
        out[key.strip()] = parse_value(val.strip())
        source[key.strip()] = f"--set {item}"
    for key, option in (explicit or {}).items():
        if key in out:
            raise ConfigError(f"{source[key]} conflicts with {option}: give {key} once, "
                              f"with {option}")
    return out


def float_list(text: str, name: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{name} {text!r}: expected comma-separated numbers") from None
    if not vals:
        raise ValueError(f"{name}: no values given")
    return vals


_SEEDS_VALID = "expected comma-separated positive integers, each once (e.g. --seeds 1,2,3)"


def seed_list(text: str | None) -> list[int] | None:
    """``--seeds 1,2,3`` -> [1, 2, 3] (None when the option is not given).  Each item a
    positive integer, none twice; anything else is a one-line ValueError naming the value."""
    if text is None:
        return None
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or not any(items):
        raise ValueError(f"--seeds {text!r}: no seeds given; {_SEEDS_VALID}")
    seeds = []
    for t in items:
        if not t:
            raise ValueError(f"--seeds {text!r}: an empty item; {_SEEDS_VALID}")
        if not re.fullmatch(r"-?[0-9]+", t):
            raise ValueError(f"--seeds {text!r}: {t!r} is not an integer; {_SEEDS_VALID}")
        v = int(t)
        if v < 1:
            raise ValueError(f"--seeds {text!r}: {v} is not a positive integer; {_SEEDS_VALID}")
        if v in seeds:
            raise ValueError(f"--seeds {text!r}: seed {v} is given twice (each replicate needs "
                             f"its own seed); {_SEEDS_VALID}")
        seeds.append(v)
    return seeds


def explicit_options(seeds) -> dict:
    """The parameters set by options of the DEM sweep commands (``overrides(explicit=)``):
    R_n, the model and, with ``--seeds``, the seed (a seed in --set or --config then
    conflicts)."""
    out = {"Rn": "--rn", "model": "--model"}
    if seeds is not None:
        out["seed"] = "--seeds"
    return out


def add_seeds_option(p) -> None:
    """``--seeds LIST`` of ``dembc sweep`` and ``dembc pipeline``."""
    p.add_argument("--seeds", default=None, metavar="LIST",
                   help="replicates: run every (model, R_n) case once per seed, e.g. 1,2,3 "
                        "(folders <model>_rn<R_n>_seed<seed>); the results are aggregated "
                        "per R_n (mean, s.e.) in aggregate.json and the fits weighted by them. "
                        "Default: one case with the preset's seed (or --set seed=N)")


def model_list(text: str) -> list[str]:
    """``--model clumps,spheres`` -> the models, each checked."""
    models = [m.strip() for m in text.split(",") if m.strip()]
    if not models:
        raise ValueError("--model: no particle model given (clumps, spheres)")
    for m in models:
        if m not in MODELS:
            raise ValueError(f"--model {m!r}: must be clumps or spheres")
    return models


def add_distribution_options(p, what: str = "cases") -> None:
    """``--jobs``, ``--threads-per-case`` and ``--scheduler`` of the commands that run DEM cases
    (``dembc sweep``, ``dembc pipeline``): the local pool or dask.distributed (docs/cluster.md)."""
    p.add_argument("--jobs", type=int, default=1,
                   help=f"{what} run at the same time in the local pool (each gets cores/jobs "
                        "threads)")
    p.add_argument("--threads-per-case", type=int, default=None, metavar="N",
                   help="numba threads of each case (default: cores/jobs; with --scheduler: "
                        "a worker's cores); the same as --set threads=N")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help=f"run the {what} on dask.distributed: tcp://HOST:PORT, a scheduler "
                        "file (*.json) or local:N (N local workers); pip install "
                        "'dembc[cluster]'; docs/cluster.md")
