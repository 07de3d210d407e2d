"""A campaign over a blend's particle share, and a surrogate trained over it (issue 24, item 3), on synthetic
run folders drawn from a known rule: the plan varies the share of its base's one particle species, the
dataset carries it, training gives every form the share as one more input, and the answers follow it."""

import numpy as np
import pytest

from fiberdesign import Scene
from fiberdesign.scene import Particles
from fiberdesign.surrogate.dataset import build_dataset, dataset_hash, gather
from fiberdesign.surrogate.envelope import check_design
from fiberdesign.surrogate.plan import SamplingPlan
from fiberdesign.surrogate.training import train

BASE = Scene(particles=(Particles(diameter="2.1 mm", share=0.25),)).replace(
    fiber__stiffness_calibration=59.5, operation__fiber_loading=15.0)
RANGES = {"loading": {"low": "4 g/L", "high": "30 g/L"}, "stiffness": {"low": "150 MPa", "high": "300 MPa"},
          "rate": {"low": "0.5 kg/s", "high": "1.5 kg/s"}, "viscosity": {"low": "40 cP", "high": "80 cP"},
          "particle_share": {"low": 0, "high": 0.75, "scale": "linear"}}


def truth(loading, share):
    """Bridging rises with the loading and falls as particles replace fibers: logit = 3 ln(L / 12) - 4 share."""
    return 1 / (1 + np.exp(-(3 * np.log(loading / 12.0) - 4.0 * share)))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, save_synthetic_run):
    folder = tmp_path_factory.mktemp("blend")
    root = folder / "runs"
    BASE.to_toml(folder / "base.toml")
    plan = SamplingPlan.from_dict({"plan": {"base": "base.toml", "points": 200, "sampler_seed": 4},
                                   "variables": RANGES}, root=folder)
    rng = np.random.default_rng(1)
    design = plan.design()
    for i, _, scene in plan.scenes():
        assert scene.particles[0].share == pytest.approx(design.particle_share[i])  # the plan moves the share
        p = truth(design.loading[i], design.particle_share[i])
        save_synthetic_run(root / f"run{i:03d}", scene, "permanent" if rng.uniform() < p else "none")
    return root


def test_the_dataset_of_a_share_campaign_carries_the_share_and_a_fiber_dataset_does_not(campaign, tmp_path,
                                                                                         save_synthetic_run):
    table = build_dataset([campaign])
    assert table.particle_share.between(0, 0.75).all() and table.particle_share.nunique() > 100
    assert "particle_share_percent" in table and dataset_hash(table) == dataset_hash(table.sample(frac=1.0))
    save_synthetic_run(tmp_path / "fiber" / "run", Scene(), "none")
    assert "particle_share" not in build_dataset([tmp_path / "fiber"])


def test_a_model_trained_over_the_share_answers_along_it(campaign):
    gathered = gather([campaign])
    model, comparison, _ = train(gathered.table, gathered.base, repeats=1, bootstrap_draws=0, noise_draws=0)
    forms = comparison[comparison.family != "threshold"].candidate
    assert model.feature_set.endswith("+blend") and forms.str.endswith("+blend").all()
    assert "particle_share" in model.ranges
    inside = {"loading": 15.0, "stiffness": 220e6, "rate": 1.0, "viscosity": 0.06}  # the middle of the box
    p = [check_design(model, {**inside, "particle_share": s}).probability for s in (0.0, 0.35, 0.7)]
    want = [truth(15.0, s) for s in (0.0, 0.35, 0.7)]
    assert p[0] > p[1] > p[2]  # the answers fall with the share, as the rule does
    assert np.abs(np.subtract(p, want)).max() < 0.2, (p, want)
