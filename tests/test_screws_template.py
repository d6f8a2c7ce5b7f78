"""The paper's three-region template and our bank."""

import numpy as np
import pytest

from screwsight.screws.template import BACKGROUND, HEAD, RECESS, paper_template, render_head, template_bank


def test_paper_template_three_regions_12px():
    t = paper_template(12.0)
    assert t.shape == (12, 12) and t.dtype == np.float32
    assert t[0, 0] == pytest.approx(BACKGROUND)                    # corner: background
    assert t[5:7, 5:7].mean() == pytest.approx(RECESS, abs=0.02)   # centre: the cross
    # a point on the disc between the arms (45 deg, half radius): white head
    assert t[3, 3] == pytest.approx(HEAD, abs=0.05) or t[3, 8] == pytest.approx(HEAD, abs=0.05)
    assert set(np.unique(np.round(t, 3))) >= {0.0, 0.5, 1.0}


def test_render_head_area_matches_disc():
    d = 20.0
    t = render_head(31, d, recess=1.0)  # no visible cross: a plain disc
    assert t.sum() == pytest.approx(np.pi * (d / 2) ** 2, rel=0.01)


def test_bank_shapes_and_masks():
    bank = template_bank(0.0006)
    sizes = {b.image.shape for b in bank}
    assert len(sizes) == 1
    n = next(iter(sizes))[0]
    assert n % 2 == 1
    assert {b.kind for b in bank} == {"dark_ground", "bright_ground", "dark_head", "glare"}
    for b in bank:
        area = b.mask.sum()
        r_px = b.diameter_px / 2
        assert area == pytest.approx(np.pi * (1.25 * r_px) ** 2, rel=0.1)


def test_bank_spans_fifteen_dimensions():
    # A look is a mix of three region images (ground, head, recess) with the
    # same coverage fractions, so after the mean is removed the 48 templates
    # (3 sizes x 4 rotations x 4 looks) span the 3 head discs and the 12
    # recesses: 15 dimensions. The detector scores the bank through them.
    bank = template_bank(0.0006)
    n = bank[0].image.shape[0]
    yy, xx = np.mgrid[0:n, 0:n] - (n - 1) / 2.0
    mask = (np.hypot(xx, yy) <= 1.25 * 0.008 / 0.0006 / 2).ravel()
    t = np.stack([b.image.ravel()[mask] for b in bank]).astype(np.float64)
    t -= t.mean(axis=1, keepdims=True)
    sv = np.linalg.svd(t, compute_uv=False)
    assert len(bank) == 48
    assert np.sum(sv > 1e-6 * sv[0]) == 15
