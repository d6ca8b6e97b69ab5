"""Shared option parsing of the DEM subcommands: presets, TOML files and --set KEY=VALUE."""
from __future__ import annotations

import tomllib


def parse_value(text: str):
    """A --set value as TOML (numbers, booleans, [lists], "strings"); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def overrides(config_path: str | None, sets: list[str]) -> dict:
    """Parameters from a TOML file (flat keys, or a [shear]/[triax] table) then --set pairs."""
    out: dict = {}
    if config_path:
        try:
            with open(config_path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise FileNotFoundError(f"config file {config_path} does not exist") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{config_path}: not valid TOML ({exc})") from None
        for key, val in data.items():
            if isinstance(val, dict):
                out.update(val)
            else:
                out[key] = val
    for item in sets or []:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        key, val = item.split("=", 1)
        out[key.strip()] = parse_value(val.strip())
    return out


def float_list(text: str, name: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{name} {text!r}: expected comma-separated numbers") from None
    if not vals:
        raise ValueError(f"{name}: no values given")
    return vals
