"""texfuse.lights: the light vector convention, parsing of --light specs, bad input."""

import numpy as np
import pytest

from texfuse import DirectionalLight, PointLight, TexfuseError
from texfuse.lights import parse_light


def test_directional_light_points_against_its_direction():
    light = DirectionalLight((0, -2, 0))
    assert np.allclose(light.to_light, [0, 1, 0])  # L = -direction / |direction|
    assert np.array_equal(light.color, [1, 1, 1]) and light.intensity == 1.0


def test_parse_forms():
    d = parse_light("dir:1,-1,-1")
    assert isinstance(d, DirectionalLight) and np.array_equal(d.direction, [1, -1, -1])
    p = parse_light("point:0,2,3:color=1,0.9,0.8:intensity=0.5")
    assert isinstance(p, PointLight)
    assert np.array_equal(p.position, [0, 2, 3]) and np.allclose(p.color, [1, 0.9, 0.8]) and p.intensity == 0.5
    q = parse_light("point:0,2,3:1,0,0:2")  # bare colour and intensity
    assert np.array_equal(q.color, [1, 0, 0]) and q.intensity == 2.0
    assert np.array_equal(p.attenuation, [1, 0, 0])  # no fall-off by default
    assert isinstance(parse_light("directional:0,0,-1"), DirectionalLight)


@pytest.mark.parametrize("spec", ["dir", "sun:1,1,1", "dir:1,1", "dir:a,b,c", "dir:0,0,0", "point:0,0,0:shine=3",
                                  "point:0,0,0:intensity=-1", "point:0,0,0:color=1,1", "dir:1,1,1:color=-1,0,0"])
def test_bad_specs(spec):
    with pytest.raises(TexfuseError):
        parse_light(spec)


def test_bad_lights():
    with pytest.raises(TexfuseError, match="zero vector"):
        DirectionalLight((0, 0, 0))
    with pytest.raises(TexfuseError, match="direction"):
        DirectionalLight((np.nan, 0, 1))
    with pytest.raises(TexfuseError, match="intensity"):
        PointLight((0, 0, 0), intensity=np.inf)
    with pytest.raises(TexfuseError, match="attenuation"):
        PointLight((0, 0, 0), attenuation=(0, 0, 0))


def test_inputs_not_modified():
    d = np.array([1.0, -1.0, 0.5])
    light = DirectionalLight(d)
    light.direction[0] = 7
    assert d[0] == 1.0
