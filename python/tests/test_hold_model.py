"""The hold model's shipped constants (crates/semantic/src/hold.rs) are what
scripts/fit_hold_model.py fits to the rehearsal lines in data/rehearsals."""

import importlib.util
import re

import numpy as np

from conftest import REPO


def load_script():
    spec = importlib.util.spec_from_file_location("fit_hold_model", REPO / "scripts" / "fit_hold_model.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def shipped():
    """FITTED's mean, scale, weights and bias as written in hold.rs."""
    text = (REPO / "crates" / "semantic" / "src" / "hold.rs").read_text()
    body = text[text.index("pub const FITTED"):]
    arrays = {
        name: np.array([float(v) for v in re.findall(r"-?\d\.\d+e[-+]\d+", block)])
        for name, block in re.findall(r"(mean|scale|weights): \[([^\]]*)\]", body)
    }
    bias = float(re.search(r"bias: (-?\d\.\d+e[-+]\d+)", body).group(1))
    return arrays["mean"], arrays["scale"], arrays["weights"], bias


def test_the_shipped_hold_model_is_the_fit_of_the_committed_rehearsals():
    fit = load_script()
    logs = sorted(str(p) for p in (REPO / "data" / "rehearsals").glob("strict-seeds-*.log.gz"))
    assert len(logs) == 5, logs
    rows = fit.rows_of(logs)
    assert len(rows) == 11761
    mean, scale, weights, bias = fit.fit(rows, 1000.0)
    s_mean, s_scale, s_weights, s_bias = shipped()
    assert len(s_weights) == len(weights) == 16
    # hold.rs keeps seven significant digits.
    np.testing.assert_allclose(s_mean, mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(s_scale, scale, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(s_weights, weights, rtol=1e-5, atol=1e-7)
    assert abs(s_bias - bias) < 1e-7
