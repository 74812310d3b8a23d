"""What the paper's printed Section 5 parameter list does (docs/results.md):

    python -m baselines.printed_params_check

It violates the paper's own constraints, so the policy refuses it; with validation
explicitly skipped the experiment is run and its metrics printed."""
from __future__ import annotations

import json
import warnings

from .experiments import run_wmr, wmr_metrics
from .params import paper_printed_wmr_params


def main() -> dict:
    try:
        paper_printed_wmr_params(validate=True)
    except ValueError as exc:
        print(f"validate=True  -> ValueError: {exc}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        params = paper_printed_wmr_params(validate=False)
    m = wmr_metrics(run_wmr(seed=0, duration=30.0, policy_options={"params": params}))
    print("validate=False -> " + json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in m.items()}, indent=1))
    return m


if __name__ == "__main__":
    main()
