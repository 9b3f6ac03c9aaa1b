"""The CSS constellation (Eq. 5-8, 25), the CssAlbedo core and its FMU through FMPy."""

import math

import numpy as np
import pytest

from conftest import ALBEDO_DATA
from cosim.runtime.build import build_fmu
from cosim.runtime.fmi import FmuError, FmuInstance
from fmus.common.attitude import mrp_to_dcm, random_mrp
from fmus.common.constants import AU
from fmus.common.earth import dcm_EN
from fmus.common.errors import ConfigError
from fmus.css_albedo import AlbedoMap, albedo_ratio
from fmus.css_albedo.constellation import Constellation, ConstellationError, platform_layout
from fmus.css_albedo.core import CssAlbedoCore, make_albedo_map


def test_default_layout_has_four_photodiodes_on_each_of_six_faces():
    c = Constellation.default()
    assert len(c) == 24 and c.names[12] == "face4-css1"
    assert np.allclose(np.linalg.norm(c.normals_B, axis=1), 1.0)
    assert np.allclose(c.normals_B.sum(axis=0), 0.0, atol=1e-12)          # symmetric set
    face4 = c.normals_B[12:16]
    assert np.allclose(face4 @ [-1, 0, 0], math.cos(math.radians(30)))   # tilted 30 deg
    assert np.all(c.fov == math.radians(60)) and np.all(c.i_max == 1.0)
    assert len(Constellation.from_toml("one-per-face")) == 6


def test_direct_current_cosine_law_fov_cut_off_shadow_and_distance():
    c = Constellation([{"normal_B": [1, 0, 0], "fov_deg": 60, "i_max_A": 2.0},
                       {"normal_B": [0, 1, 0], "fov_deg": 89, "i_max_A": 1.0}])
    def sun(deg):
        return [math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0]
    assert np.allclose(c.direct(sun(0)), [2.0, 0.0])
    assert np.allclose(c.direct(sun(59)), [2 * math.cos(math.radians(59)), math.sin(math.radians(59))])
    assert c.direct(sun(61))[0] == 0.0                                     # outside the 60 deg FOV
    assert np.allclose(c.direct(sun(0), shadow=0.25), [0.5, 0.0])
    assert np.allclose(c.direct(sun(0), sun_distance=2 * AU), [0.5, 0.0])  # inverse square
    assert np.allclose(c.vector([1.0, 2.0]), [1.0, 2.0, 0.0])


@pytest.mark.parametrize("table, words", [
    ({"normal_B": [1, 1, 0], "fov_deg": 60, "i_max_A": 1}, "has norm 1.41421"),
    ({"normal_B": [0, 0, 0], "fov_deg": 60, "i_max_A": 1}, "zero is not allowed"),
    ({"normal_B": [1, 0, 0], "fov_deg": 0, "i_max_A": 1}, r"outside \(0, 180\]"),
    ({"normal_B": [1, 0, 0], "fov_deg": 200, "i_max_A": 1}, r"outside \(0, 180\]"),
    ({"normal_B": [1, 0, 0], "fov_deg": 60}, "missing i_max_A"),
    ({"normal_B": [1, 0], "fov_deg": 60, "i_max_A": 1}, "three finite numbers"),
    ({"normal_B": [1, 0, 0], "fov_deg": 60, "i_max_A": 1, "gain": 2}, "unknown field"),
])
def test_bad_photodiodes_are_refused_naming_the_photodiode(table, words):
    with pytest.raises(ConstellationError, match=words) as info:
        Constellation([{"normal_B": [0, 0, 1], "fov_deg": 60, "i_max_A": 1}, table])
    assert "photodiode 2" in str(info.value)


def test_constellation_toml_round_trip_and_bad_files(tmp_path):
    c = Constellation(platform_layout(tilt_deg=20, fov_deg=50, i_max_A=0.5), name="test")
    path = tmp_path / "c.toml"
    path.write_text(c.to_toml())
    d = Constellation.from_toml(path)
    assert np.allclose(d.normals_B, c.normals_B) and np.allclose(d.fov, c.fov) and d.names == c.names
    path.write_text("[[photodiode]\nnormal_B = 1")
    with pytest.raises(ConstellationError, match="not valid TOML"):
        Constellation.from_toml(path)
    with pytest.raises(ConstellationError, match="cannot read"):
        Constellation.from_toml(tmp_path / "nope.toml")


def _state(seed=0):
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(3)
    r = 7.1e6 * r / np.linalg.norm(r)
    # the sun 40 deg from the zenith: the spacecraft sees sunlit ground
    side = np.cross(r, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    s = AU * (math.cos(0.7) * r / np.linalg.norm(r) + math.sin(0.7) * side)
    return r, s, random_mrp(rng), 1.0, 0.7


def test_core_albedo_is_the_integral_in_the_earth_fixed_frame():
    c = Constellation.default()
    amap = AlbedoMap.constant(0.3)
    core = CssAlbedoCore(c, amap, noise_std=0.0)
    for seed in range(4):
        r, s, sigma, shadow, gmst = _state(seed)
        out = core.evaluate(r, s, sigma, shadow, gmst)
        e = dcm_EN(gmst)
        normals_E = (e @ mrp_to_dcm(sigma).T @ c.normals_B.T).T
        ratio = albedo_ratio(amap, e @ r, e @ s, normals_E, c.fov)
        expected = ratio * AU ** 2 / (s @ s)
        assert np.allclose(out["I_albedo"], expected, rtol=1e-12, atol=0)
        assert np.allclose(out["albedo_B"], expected @ c.normals_B)
        s_B = mrp_to_dcm(sigma) @ (s - r) / np.linalg.norm(s - r)
        assert np.allclose(out["sHat_B"], s_B)
        direct = c.direct(s_B, 1.0, np.linalg.norm(s - r))
        assert np.allclose(out["I"], direct + expected)
        assert np.allclose(out["y_css_B"], (direct + expected) @ c.normals_B)


def test_core_in_eclipse_keeps_only_the_albedo_and_none_model_has_none():
    c = Constellation.default()
    r, s, sigma, _, gmst = _state(1)
    core = CssAlbedoCore(c, AlbedoMap.constant(0.3), noise_std=0.0)
    out = core.evaluate(r, s, sigma, 0.0, gmst)
    assert np.allclose(out["I"], out["I_albedo"])
    bare = CssAlbedoCore(c, None, noise_std=0.0).evaluate(r, s, sigma, 1.0, gmst)
    assert bare["I_albedo"] == [0.0] * 24


def test_noise_statistics_bias_scale_and_seed():
    c = Constellation([{"normal_B": [1, 0, 0], "fov_deg": 60, "i_max_A": 1.0, "bias_A": 0.01,
                        "scale": 1.1}])
    core = CssAlbedoCore(c, None, noise_std=0.02, seed=3)
    r, s = np.array([7.1e6, 0, 0]), np.array([AU, 0, 0])
    samples = np.array([core.evaluate(r, s, [0, 0, 0], 1.0, 0.0)["I"][0] for _ in range(4000)])
    d = np.linalg.norm(s - r)
    expected = 1.1 * (AU / d) ** 2 + 0.01
    assert abs(samples.mean() - expected) < 4 * 0.02 / math.sqrt(4000)
    assert abs(samples.std() / 0.02 - 1) < 4 / math.sqrt(8000)
    again = CssAlbedoCore(c, None, noise_std=0.02, seed=3)
    assert [again.evaluate(r, s, [0, 0, 0], 1.0, 0.0)["I"][0] for _ in range(5)] == samples[:5].tolist()


def test_relative_noise_scales_with_the_current_and_leaves_dark_photodiodes_clean():
    c = Constellation([{"normal_B": [1, 0, 0], "fov_deg": 60, "i_max_A": 2.0},
                       {"normal_B": [-1, 0, 0], "fov_deg": 60, "i_max_A": 2.0}])
    core = CssAlbedoCore(c, None, noise_std=0.02, seed=4, noise_model="relative")
    r, s = np.array([7.1e6, 0, 0]), np.array([AU, 0, 0])
    samples = np.array([core.evaluate(r, s, [0, 0, 0], 1.0, 0.0)["I"] for _ in range(4000)])
    lit = 2.0 * (AU / np.linalg.norm(s - r)) ** 2
    # std = noise_std I / I_max = 0.02 * lit / 2 on the lit one, nothing on the dark one
    assert abs(samples[:, 0].std() / (0.02 * lit / 2.0) - 1) < 4 / math.sqrt(8000), samples[:, 0].std()
    assert np.all(samples[:, 1] == 0.0)
    with pytest.raises(ConfigError, match="noise_model='gaussian': choose one of absolute, relative"):
        CssAlbedoCore(c, None, noise_model="gaussian")


def test_core_refuses_bad_settings_and_nan_inputs():
    c = Constellation.default()
    with pytest.raises(ConfigError, match="albedo_model='cloudy': choose one of map, lookup, constant, none"):
        make_albedo_map("cloudy")
    with pytest.raises(ConfigError, match="noise_std"):
        CssAlbedoCore(c, None, noise_std=-1)
    core = CssAlbedoCore(c, None)
    with pytest.raises(Exception, match=r"input sigma_BN\[2\] is nan"):
        core.evaluate([7e6, 0, 0], [AU, 0, 0], [0, np.nan, 0], 1.0, 0.0)


@pytest.fixture(scope="module")
def css_fmus(tmp_path_factory):
    """CssAlbedo built twice: default constellation with the CERES clear-sky 1x1 map bundled, and
    the one-per-face constellation with no map."""
    out = tmp_path_factory.mktemp("css_fmus")
    mapped = build_fmu("CssAlbedo", out / "mapped",
                       albedo_map=ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_1x1.csv")
    bare = build_fmu("CssAlbedo", out / "bare", constellation="one-per-face")
    return mapped, bare


def _inputs(r, s, sigma, shadow, gmst):
    values = {f"r_BN_N[{i + 1}]": r[i] for i in range(3)}
    values.update({f"r_SN_N[{i + 1}]": s[i] for i in range(3)})
    values.update({f"sigma_BN[{i + 1}]": sigma[i] for i in range(3)})
    values.update({"shadow": shadow, "gmst": gmst})
    return values


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
def test_fmu_equals_the_core_with_the_bundled_map(css_fmus):
    mapped, _ = css_fmus
    c = Constellation.default()
    core = CssAlbedoCore(c, AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_1x1.csv"),
                         noise_std=0.02, seed=11)
    names = [f"I[{i}]" for i in range(1, 25)] + [f"I_albedo[{i}]" for i in range(1, 25)]
    with FmuInstance(mapped, "css") as fmu:
        fmu.set({"seed": 11})
        state = _state(2)
        fmu.set(_inputs(*state))
        fmu.initialize(0.0, 10.0)
        first = fmu.get(names)
        expected = core.evaluate(*state)
        assert first == expected["I"] + expected["I_albedo"]
        assert max(expected["I_albedo"]) > 0.01
        state = _state(3)
        fmu.set(_inputs(*state))
        fmu.step(0.0, 1.0)
        expected = core.evaluate(*state)
        assert fmu.get(names) == expected["I"] + expected["I_albedo"]
        assert not [line for line in fmu.log if "embedded" in line]


def test_fmu_one_per_face_falls_back_to_the_embedded_map_and_says_so(css_fmus):
    _, bare = css_fmus
    with FmuInstance(bare, "css") as fmu:
        assert "I[6]" in fmu.variables and "I[7]" not in fmu.variables
        fmu.set({**_inputs(*_state(2)), "noise_std": 0.0})
        fmu.initialize(0.0, 10.0)
        assert any("embedded Table 1 lookup, clear sky, season 3" in line for line in fmu.log), fmu.log
        assert max(fmu.get([f"I_albedo[{i}]" for i in range(1, 7)])) > 0.0


def test_fmu_refuses_an_unknown_albedo_model_with_the_allowed_values(css_fmus):
    _, bare = css_fmus
    with FmuInstance(bare, "css") as fmu:
        fmu.set({"albedo_model": "fancy"})
        with pytest.raises(FmuError) as info:
            fmu.initialize(0.0, 10.0)
        assert "choose one of map, lookup, constant, none" in str(info.value)


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
def test_fmu_reads_a_map_named_at_run_time(css_fmus, monkeypatch):
    _, bare = css_fmus
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    with FmuInstance(bare, "css") as fmu:
        fmu.set({**_inputs(*_state(2)), "noise_std": 0.0,
                 "albedo_map_file": "Earth_ALB_2018_CERES_All_10x10.csv"})
        fmu.initialize(0.0, 10.0)
        got = fmu.get([f"I_albedo[{i}]" for i in range(1, 7)])
    core = CssAlbedoCore(Constellation.from_toml("one-per-face"),
                         AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_All_10x10.csv"),
                         noise_std=0.0)
    assert got == core.evaluate(*_state(2))["I_albedo"]


def test_build_refuses_a_bad_constellation(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[photodiode]]\nnormal_B = [1, 1, 0]\nfov_deg = 60\ni_max_A = 1\n')
    with pytest.raises(ConstellationError, match="photodiode 1: normal_B"):
        build_fmu("CssAlbedo", tmp_path / "out", constellation=bad)
    assert not (tmp_path / "out" / "CssAlbedo.fmu").exists()
