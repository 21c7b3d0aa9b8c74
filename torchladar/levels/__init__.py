"""The fidelity ladder: one scene, several ways to compute it (``docs/conventions.md``, "The fidelity ladder").

=============  ==============================================================  ==========
level          what it computes                                                module
=============  ==============================================================  ==========
``passband``   thesis section 5.3 as written: stand-in carrier, 10 GS/s         passband
``if``         the photocurrent in closed form at IF, the RF chain at 10 GS/s   passband
``baseband``   the IF band's complex envelope at 1.25 GS/s                      baseband
``beat``       the dechirped beat signal at ~2x LPF2, in the range window only  beat
``rician``     envelope receiver: exact mean, noise of closed-form profile     rician
``budget``     closed form: beat's (envelope: rician's) expectations, no draws  closed_form
``auto``       the cheapest level whose calibrated error is within tolerance    auto
=============  ==============================================================  ==========
"""

from torchladar.levels.baseband import BasebandLevel
from torchladar.levels.beat import BeatLevel
from torchladar.levels.common import Setup
from torchladar.levels.passband import IFLevel, PassbandLevel
from torchladar.levels.per_scene import PerSceneLevel
from torchladar.levels.rician import RicianLevel

LEVELS = {"passband": PassbandLevel, "if": IFLevel, "baseband": BasebandLevel, "beat": BeatLevel,
          "rician": RicianLevel}
#: cheapest first
COST_ORDER = ("budget", "beat", "rician", "baseband", "if", "passband")
#: the levels whose output has no noise: ``budget`` is the beat level's expectations in closed form (no
#: random numbers, torchladar/levels/closed_form.py); every other level draws the receiver's noise
NOISE_FREE_LEVELS = ("budget",)

#: the levels that compute once per scene what a per-trial scene needs per distinct scene
#: (:class:`~torchladar.levels.per_scene.PerSceneLevel`; the others take per-trial tensors directly)
PER_SCENE_LEVELS = ("rician",)


def make_level(fidelity: str, setup: Setup, budget_on_rician: bool = False):
    """The level that computes ``setup`` at ``fidelity``; a per-trial scene at a level of
    :data:`PER_SCENE_LEVELS` runs as its distinct scenes. ``budget``: the level whose expectations
    the closed form evaluates (:mod:`~torchladar.levels.closed_form`): the beat level's, or with
    ``budget_on_rician`` (the envelope receiver in rician's domain,
    :func:`~torchladar.levels.auto.budget_on_rician`) the rician level's."""
    if fidelity == "budget":
        return RicianLevel(setup) if budget_on_rician else BeatLevel(setup)
    cls = LEVELS[fidelity]
    if fidelity in PER_SCENE_LEVELS and setup.scene.per_trial:
        return PerSceneLevel(cls, setup)
    return cls(setup)


__all__ = ["LEVELS", "COST_ORDER", "NOISE_FREE_LEVELS", "PER_SCENE_LEVELS", "Setup", "make_level", "PassbandLevel",
           "IFLevel", "BasebandLevel", "BeatLevel", "RicianLevel", "PerSceneLevel"]
