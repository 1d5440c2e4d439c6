"""The libFuzzer harnesses of tests/fuzz/ (README there): the regression corpus (every input of
the hardening findings and every later fuzz finding) and a short bounded campaign (4 harness builds x 10 s) with
ASan + UBSan, double and float. The longer campaign is `make fuzz`.

Needs clang with libFuzzer (Debian: clang libclang-rt-14-dev, installed by .ci/run); skipped with
the reason otherwise, unless BDQ_REQUIRE_FUZZ=1 (CI), which makes a missing clang a failure."""

from __future__ import annotations

import os

import pytest

from tests.fuzz import build as fb
from tests.fuzz import make_corpus

SHORT_CAMPAIGN_S = 10  # per binary: 4 binaries, 40 s in all


@pytest.fixture(scope="module")
def bins():
    reason = fb.missing_reason()
    if reason:
        if os.environ.get("BDQ_REQUIRE_FUZZ") == "1":
            pytest.fail(f"BDQ_REQUIRE_FUZZ=1 but {reason}")
        pytest.skip(reason)
    return fb.build()


def test_issue_corpus_is_current():
    for sub, cases in (("step", make_corpus.step_cases()), ("components", make_corpus.component_cases())):
        for name, data in cases.items():
            p = make_corpus.CORPUS / sub / f"issue10-{name}"
            assert p.exists() and p.read_bytes() == data, f"run python -m tests.fuzz.make_corpus ({p.name})"
    assert len(make_corpus.step_cases()) >= 30 and len(make_corpus.component_cases()) >= 20


def test_regression_corpus(bins):
    for h, p, rc, tail, n in fb.regress(bins):
        assert n > 0, (h, p)
        assert rc == 0, f"{h}/{p}: a corpus input violates a property or trips a sanitizer:\n{tail}"


def test_short_campaign(bins, tmp_path):
    stats = fb.campaign(SHORT_CAMPAIGN_S, bins, work=tmp_path, seed=1)
    for st in stats:
        assert st["returncode"] == 0, f"{st['harness']}/{st['precision']}:\n{st.get('failure', '')}"
        assert st.get("number_of_executed_units", 0) > 0, st
