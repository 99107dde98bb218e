import numpy as np
import pytest

from graindem.lab.repose_image import angle_of_repose, render_pile


@pytest.mark.parametrize("angle", [22.0, 29.765, 38.0])
def test_angle_of_repose_of_rendered_piles(angle):
    res = angle_of_repose(render_pile(angle, seed=5))
    assert res.angle_deg == pytest.approx(angle, abs=0.3)
    assert len(res.flanks) == 2 and res.stderr_deg > 0


def test_clean_triangle_is_exact_and_one_side_works():
    h, w = 400, 700
    yy, xx = np.mgrid[0:h, 0:w]
    surface = h - 1 - np.minimum(0.8 * h, np.tan(np.radians(33.0)) * (w / 2 - np.abs(xx - w / 2)))
    img = np.where(yy >= surface, 0.2, 0.9)
    assert angle_of_repose(img, side="left").angle_deg == pytest.approx(33.0, abs=0.1)
    # the pile may be the bright class: it is recognised by resting on the bottom
    assert angle_of_repose(1.0 - img).angle_deg == pytest.approx(33.0, abs=0.1)


def test_bad_inputs():
    with pytest.raises(ValueError, match="side"):
        angle_of_repose(np.zeros((50, 50)), side="top")
    with pytest.raises(ValueError, match="band"):
        angle_of_repose(render_pile(30.0), band=(0.9, 0.1))
