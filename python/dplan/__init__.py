"""dplan from Python: scenario stores, the model's features, closed-loop simulation with
nuPlan's metrics, and the Diffusion Planner, at C++ speed.

    import dplan
    store = dplan.Store("world.db")
    sc = store.load(store.ids(split="val")[0])
    feats = dplan.features(sc, step=20)                  # dict of NumPy arrays (official keys)
    summary = dplan.simulate(store, "idm", split="val", jobs=2)
    summary["score"]                                     # the CLS

    def my_planner(features, ego):                       # (80, 3) x, y, heading, ego frame
        ...
    dplan.simulate(store, my_planner, split="val", out="runs/mine")

docs/python.md has the whole interface.
"""
from ._core import *  # noqa: F401,F403
from ._core import __version__, git_revision  # noqa: F401


def _scenarios(self, split=None, tag=None, limit=None):
    """Every selected scenario, loaded one at a time."""
    for scenario_id in self.ids(split=split, tag=tag, limit=limit):
        yield self.load(scenario_id)


Store.scenarios = _scenarios  # noqa: F405
