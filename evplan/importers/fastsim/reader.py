"""Reading a FASTSim 3 vehicle file: YAML, checked keys, FASTSim's 1-D interpolator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evplan.errors import InputError
from evplan.validate import is_finite


def read_fastsim_yaml(text: str, source: str = "<fastsim>") -> dict:
    """Parse FASTSim YAML text into a dict, with the line of a syntax error."""
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        raise InputError(
            f"not valid YAML: {exc.problem}", source=source, row=mark.line + 1 if mark else None
        ) from None
    except yaml.YAMLError as exc:
        raise InputError(f"not valid YAML: {exc}", source=source) from None
    if not isinstance(data, dict):
        raise InputError("expected a FASTSim vehicle (a YAML mapping)", source=source)
    return data


#: Keys of a FASTSim BEV that must be positive numbers, and those that are fractions.
POSITIVE_KEYS = (
    "mass_kilograms",
    "chassis.drag_coef",
    "chassis.frontal_area_square_meters",
    "chassis.wheel_radius_meters",
    "pt_type.BEV.em.pwr_out_max_watts",
    "pt_type.BEV.res.pwr_out_max_watts",
    "pt_type.BEV.res.energy_capacity_joules",
)
FRACTION_KEYS = ("pt_type.BEV.res.min_soc", "pt_type.BEV.res.max_soc")


def get_value(d: dict, path: str, source: str, *, kind: type | tuple = (int, float)):
    """The value at a dotted ``path`` of the file, checked (a number by default: positive
    or a fraction for the keys that must be; a located error names the key)."""
    node = d
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise InputError(f"missing key {path!r} (a FASTSim 3 vehicle has it)", source=source)
        node = node[key]
    if kind in ((int, float), float) and (not is_finite(node)):
        raise InputError(f"{path} must be a finite number, got {node!r}", source=source)
    if path in POSITIVE_KEYS and not node > 0:
        raise InputError(f"{path} must be positive, got {node!r}", source=source)
    if path in FRACTION_KEYS and not 0 <= node <= 1:
        raise InputError(f"{path} must be in [0, 1], got {node!r}", source=source)
    if kind is dict and not isinstance(node, dict):
        raise InputError(f"{path} must be a mapping, got {node!r}", source=source)
    return float(node) if kind in ((int, float), float) else node


def constant_efficiency(node, path: str, source: str) -> float:
    """A FASTSim constant: a number, or ``{Constant: x}``."""
    if isinstance(node, dict) and set(node) == {"Constant"}:
        node = node["Constant"]
    if isinstance(node, bool) or not isinstance(node, int | float) or not 0 < node <= 1:
        raise InputError(
            f"{path}: expected a constant efficiency in (0, 1], got {node!r}", source=source
        )
    return float(node)


@dataclass(frozen=True)
class Curve1D:
    """FASTSim's 1-D interpolator (``Linear``, ``Step: Lower/Upper`` or ``Nearest``)."""

    x: np.ndarray
    y: np.ndarray
    strategy: str

    def __call__(self, xq: np.ndarray) -> np.ndarray:
        xq = np.clip(np.asarray(xq, float), self.x[0], self.x[-1])
        if self.strategy == "linear":
            return np.interp(xq, self.x, self.y)
        if self.strategy == "nearest":
            i = np.clip(np.searchsorted(self.x, xq), 1, len(self.x) - 1)
            left = (xq - self.x[i - 1]) <= (self.x[i] - xq)
            return np.where(left, self.y[i - 1], self.y[i])
        if self.strategy == "lower":
            return self.y[np.clip(np.searchsorted(self.x, xq, side="right") - 1, 0, None)]
        return self.y[np.clip(np.searchsorted(self.x, xq, side="left"), 0, len(self.x) - 1)]


def _strategy(node, path: str, source: str) -> str:
    if node == "Linear":
        return "linear"
    if node == "Nearest":
        return "nearest"
    if isinstance(node, dict) and node.get("Step") in ("Lower", "Upper"):
        return node["Step"].lower()
    raise InputError(
        f"{path}: interpolation strategy {node!r} is not supported "
        "(Linear, Nearest, Step: Lower, Step: Upper)",
        source=source,
    )


def _axis(values, path: str, source: str, *, increasing: bool) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path} must be a list of numbers", source=source) from None
    if a.ndim != 1 or a.size < 2 or not np.all(np.isfinite(a)):
        raise InputError(f"{path} must be a list of at least 2 finite numbers", source=source)
    if increasing and np.any(np.diff(a) <= 0):
        raise InputError(f"{path} must increase strictly", source=source)
    return a


def motor_curve(em: dict, source: str) -> Curve1D:
    """FASTSim's motor efficiency vs output-power fraction (``eff_interp_achieved``)."""
    path = "pt_type.BEV.em.eff_interp_achieved"
    node = em.get("eff_interp_achieved")
    if isinstance(node, dict) and set(node) == {"Interp1D"}:  # older FASTSim 3 layout
        node = node["Interp1D"]
    if isinstance(node, dict) and "x" in node and "f_x" in node:  # {x, f_x, strategy}
        x = _axis(node["x"], f"{path}.x", source, increasing=True)
        y = _axis(node["f_x"], f"{path}.f_x", source, increasing=False)
    elif isinstance(node, dict) and isinstance(node.get("data"), dict):
        data = node["data"]
        grid = data.get("grid")
        if not isinstance(grid, list) or len(grid) != 1:
            raise InputError(
                f"{path}: expected a 1-D curve over the power fraction (grid: [[...]])",
                source=source,
            )
        x = _axis(grid[0], f"{path}.data.grid", source, increasing=True)
        y = _axis(data.get("values"), f"{path}.data.values", source, increasing=False)
    else:
        raise InputError(
            f"missing {path} (a 1-D efficiency curve: data.grid/values or x/f_x)", source=source
        )
    if x.size != y.size:
        raise InputError(f"{path}: grid and values differ in length", source=source)
    if np.any(y <= 0) or np.any(y > 1):
        raise InputError(f"{path}: efficiencies must be in (0, 1]", source=source)
    if x[0] > 0 or x[-1] < 1:
        raise InputError(f"{path}: the power fraction must span 0 to 1", source=source)
    return Curve1D(x, y, _strategy(node.get("strategy"), f"{path}.strategy", source))


def battery_curve(eff, temp_c: float, source: str) -> Curve1D | float:
    """A constant one-way efficiency, or η(C-rate) of a CRateTemperature table at ``temp_c``."""
    path = "pt_type.BEV.res.eff_interp"
    if isinstance(eff, dict) and "CRateTemperature" in eff:
        node = eff["CRateTemperature"]
        try:
            c_rates, temps = node["data"]["grid"]
            values = np.asarray(node["data"]["values"], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{path}.CRateTemperature: expected data.grid [[C-rates], [temperatures]] "
                "and data.values",
                source=source,
            ) from None
        c = _axis(c_rates, f"{path}...grid[0]", source, increasing=True)
        t = _axis(temps, f"{path}...grid[1]", source, increasing=True)
        if values.shape != (c.size, t.size) or np.any(values <= 0) or np.any(values > 1):
            raise InputError(
                f"{path}.CRateTemperature: values must be a {c.size} x {t.size} table "
                "of efficiencies in (0, 1]",
                source=source,
            )
        y = np.array([np.interp(temp_c, t, row) for row in values])
        return Curve1D(c, y, "linear")
    return constant_efficiency(eff, path, source)
