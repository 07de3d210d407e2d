"""The campaign record (``campaign.json``): each batch once, and a resume by another command kept beside it."""

import json

from fiberdesign.surrogate.campaign import RECORD, record_batch
from fiberdesign.surrogate.plan import SamplingPlan


def test_a_batch_is_recorded_once_and_a_resume_elsewhere_is_listed(tmp_path):
    plan = SamplingPlan.from_toml("studies/plans/geometry.toml")
    record_batch(tmp_path, plan, "fiberdesign sample plan.toml --out /elsewhere", ["a", "b"])
    record_batch(tmp_path, plan, "fiberdesign sample plan.toml --out /elsewhere", ["a", "b"])
    record_batch(tmp_path, plan, "fiberdesign sample plan.toml --out data/here", ["a", "b"])
    record_batch(tmp_path, plan, "fiberdesign sample plan.toml --out data/here", ["a", "b"])
    batches = json.loads((tmp_path / RECORD).read_text())["batches"]
    assert len(batches) == 1
    assert batches[0]["command"].endswith("/elsewhere")
    assert batches[0]["resumed_by"] == ["fiberdesign sample plan.toml --out data/here"]
    record_batch(tmp_path, plan, "fiberdesign sample plan.toml --out data/here", ["a", "b", "c"])
    assert len(json.loads((tmp_path / RECORD).read_text())["batches"]) == 2
