"""The gates an estimate passes before it is written as measured.

An estimate of :mod:`cosim.identification.estimators` is *measured* only if it has the physical sign, its relative
uncertainty is small enough, the fit it comes from explains the data, and (a resonance) it lies inside the
excited band. A friction, damping or backlash whose value is within three standard deviations of zero is
*below detection*: it is written as 0 with its detection limit. Anything else is *not resolved*: it is kept out
of ``[mechanics]`` (and a nominal value falls back to the prior), with the reason.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from cosim.identification.estimators import AxisIdentification, Estimate

#: Largest relative standard deviation of a measured estimate: it lies at least three standard deviations from 0.
MAX_RELATIVE_STD = 1.0 / 3.0
#: Largest RMS weighted log residual of the frequency-response fit (each line's misfit in units of its own
#: uncertainty, at least 0.2 %) for the estimates that come from it.
MAX_FIT_RESIDUAL = 5.0

MEASURED = "measured"
BELOW_DETECTION = "below detection"
NOT_RESOLVED = "not resolved"


@dataclasses.dataclass(frozen=True)
class Verdict:
    """What a gate decided about one estimate.

    Attributes
    ----------
    status : str
        ``"measured"``, ``"below detection"`` (written as 0) or ``"not resolved"`` (kept out).
    reason : str
        Why it is not measured ("" if it is).
    detection_limit : float or None
        Three standard deviations, for an estimate below detection [its unit].
    """

    status: str
    reason: str = ""
    detection_limit: float | None = None

    @property
    def measured(self) -> bool:
        return self.status == MEASURED

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "reason": self.reason, "detection_limit": self.detection_limit}


def judge(estimate: Estimate, *, detectable_zero: bool = False, fit_residual: float | None = None,
          band_Hz: tuple[float, float] | None = None, needs: Verdict | None = None,
          needs_name: str = "", detection_floor: float = 0.0) -> Verdict:
    """The verdict on one estimate.

    Parameters
    ----------
    estimate : Estimate
    detectable_zero : bool
        A quantity that may be physically zero (friction, damping, backlash): within three standard deviations
        of zero it is below detection.
    fit_residual : float or None
        RMS weighted log residual of the frequency-response fit it comes from.
    band_Hz : (float, float) or None
        The excited band, for a frequency.
    needs : Verdict or None
        The verdict of the estimate this one is derived from (``needs_name``): it must be measured.
    detection_floor : float
        Smallest value the method can tell from zero besides three standard deviations (e.g. three times the RMS
        misfit of the fit it comes from) [its unit].
    """
    value, std = estimate.value, estimate.std
    if not (math.isfinite(value) and math.isfinite(std)):
        return Verdict(NOT_RESOLVED, "the fit gave no finite value or uncertainty")
    if needs is not None and not needs.measured:
        return Verdict(NOT_RESOLVED, f"{needs_name} is {needs.status}")
    if fit_residual is not None and not fit_residual <= MAX_FIT_RESIDUAL:
        return Verdict(NOT_RESOLVED, f"the frequency-response fit does not explain the data (weighted residual "
                                     f"{fit_residual:.3g}, at most {MAX_FIT_RESIDUAL:g})")
    limit = max(3.0 * std, detection_floor)
    if detectable_zero and value < limit:
        if value < -limit:
            return Verdict(NOT_RESOLVED, f"negative ({value:.3g} +- {std:.2g} {estimate.unit}), not physical")
        return Verdict(BELOW_DETECTION, f"{value:.3g} +- {std:.2g} {estimate.unit} is below the detection limit "
                                        f"{limit:.2g} {estimate.unit}", detection_limit=limit)
    if value <= 0:
        return Verdict(NOT_RESOLVED, f"not positive ({value:.3g} {estimate.unit}), not physical")
    if band_Hz is not None and not band_Hz[0] <= value <= band_Hz[1]:
        return Verdict(NOT_RESOLVED, f"{value:.4g} Hz lies outside the excited band "
                                     f"({band_Hz[0]:g}-{band_Hz[1]:g} Hz)")
    if not std <= MAX_RELATIVE_STD * abs(value):
        return Verdict(NOT_RESOLVED, f"uncertainty too large ({value:.3g} +- {std:.2g} {estimate.unit}, more than "
                                     f"{100 * MAX_RELATIVE_STD:.0f} % of the value)")
    return Verdict(MEASURED)


def axis_verdicts(result: AxisIdentification) -> dict[str, Verdict]:
    """The verdict on every estimate of one axis, by the names of :func:`estimates` (absent ones left out)."""
    dyn, fr = result.dynamics, result.friction
    residual = dyn.rms_log_residual
    band = dyn.fitted_band_Hz
    verdicts: dict[str, Verdict] = {}
    if dyn.structure == "none":
        verdicts["J"] = Verdict(NOT_RESOLVED, dyn.structure_reason)
    else:
        verdicts["J"] = judge(dyn.J, fit_residual=residual)
    verdicts["B"] = judge(result.B, detectable_zero=True)
    # a friction within the friction curve's own misfit cannot be told from it
    coulomb = verdicts["coulomb_friction"] = judge(fr.coulomb, detectable_zero=True,
                                                   detection_floor=3.0 * fr.rms_residual_N)
    if fr.static is not None:
        verdicts["static_friction"] = judge(fr.static, needs=coulomb, needs_name="the Coulomb friction")
    if fr.stribeck_velocity is not None:
        verdicts["stribeck_velocity"] = judge(fr.stribeck_velocity, needs=verdicts.get("static_friction"),
                                              needs_name="the static friction")
    if result.presliding is not None:
        verdicts["presliding_travel"] = judge(result.presliding, needs=coulomb, needs_name="the Coulomb friction")
    if dyn.resonance_frequency is not None:
        resonance = verdicts["resonance_frequency"] = judge(dyn.resonance_frequency, fit_residual=residual,
                                                            band_Hz=band)
        for name in ("resonance_damping", "moving_mass", "screw_stiffness", "screw_damping"):
            estimate = getattr(dyn, name)
            if estimate is not None:
                verdicts[name] = judge(estimate, fit_residual=residual, needs=resonance,
                                       needs_name="the first resonance")
    if dyn.ground_stiffness is not None:
        verdicts["ground_stiffness"] = judge(dyn.ground_stiffness, fit_residual=residual)
    if dyn.dead_time is not None:
        verdicts["dead_time"] = judge(dyn.dead_time, fit_residual=residual)
    if result.backlash is not None:
        misfit = result.backlash_misfit_m if math.isfinite(result.backlash_misfit_m) else 0.0
        verdicts["backlash"] = judge(result.backlash, detectable_zero=True, needs=verdicts.get("screw_stiffness"),
                                     needs_name="the screw stiffness", detection_floor=3.0 * misfit)
    return verdicts


def estimates(result: AxisIdentification) -> dict[str, Estimate | None]:
    """Every estimate of one axis by name (``None`` where the experiments gave none)."""
    dyn, fr = result.dynamics, result.friction
    return {"J": dyn.J, "B": result.B, "coulomb_friction": fr.coulomb, "static_friction": fr.static,
            "stribeck_velocity": fr.stribeck_velocity, "presliding_travel": result.presliding,
            "resonance_frequency": dyn.resonance_frequency, "resonance_damping": dyn.resonance_damping,
            "moving_mass": dyn.moving_mass, "screw_stiffness": dyn.screw_stiffness,
            "screw_damping": dyn.screw_damping, "ground_stiffness": dyn.ground_stiffness,
            "dead_time": dyn.dead_time, "backlash": result.backlash}


def axis_warnings(axis: str, result: AxisIdentification, verdicts: dict[str, Verdict]) -> list[str]:
    """One sentence per thing the user must know: an estimate not resolved, a drift at rest."""
    out = []
    labels = {"J": "mass", "B": "damping"} if result.kind == "linear" else {}
    for name, verdict in verdicts.items():
        if verdict.status == NOT_RESOLVED:
            kept = "the prior is kept" if name in ("J", "B") else "left out of [mechanics]"
            label = labels.get(name, name.replace("_", " "))
            out.append(f"axis {axis}: {label} not resolved ({verdict.reason}); {kept}.")
    drift = result.table_sensor.drift_at_rest
    if drift is not None:
        out.append(f"axis {axis}: the position drifted at rest ({drift.value * 1e6:.3g} +- {drift.std * 1e6:.2g} "
                   "um/s); the noise at rest is the scatter about that drift.")
    return out
