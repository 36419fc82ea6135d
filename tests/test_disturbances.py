"""Wind, turbulence, gusts, aerodynamic drag, sensor errors and rotor lag (issue 12, part 1)."""

import copy
import math

import numpy as np
import pytest
import scipy.signal
from conftest import model

from slungload.control import environment as env_law
from slungload.control.environment import LawEnvironment
from slungload.control.ops import FLOAT
from slungload.derive.errors import UserError
from slungload.disturbances import Gust, Turbulence, Wind
from slungload.flight import simulate
from slungload.scenarios.flight import validate

BASE = {
    "topology": "two_quad",
    "simulation": {"duration": 4.0},
    "leader": {"points": [[0, 0, 0, 0, 0], [0.5, 0, 0, 0, 0], [1.0, 1.0, 0.2, -0.2, 20]]},
    "follower": [{"quadrotor": "quad2", "offset": [0.0, 1.0, 0.0]}],
}
EVERYTHING = {
    "wind": {"steady": [1.0, 2.0, 0.0],
             "turbulence": {"wind_speed_6m": 6.0, "altitude": 10.0, "seed": 4},
             "gust": [{"start": 1.0, "duration": 1.0, "amplitude": [0.0, -2.0, 0.5]}]},
    "aero": {"load_drag_coefficient": 0.47},
    "sensors": {"seed": 5, "latency_steps": 2,
                "sigma": {"position": [0.01] * 3, "velocity": [0.01] * 3,
                          "attitude": [0.002] * 3, "rate": [0.005] * 3},
                "bias": {"attitude": [0.001, -0.001, 0.0], "velocity": [0.0, 0.0, 0.01]}},
    "motors": {"time_constant": 0.03, "rate_limit": 30000.0},
}


def fly(extra, loop="auto", topology="two_quad"):
    raw = copy.deepcopy({**BASE, **extra, "topology": topology})
    if topology != "two_quad":
        raw.pop("follower")
    s = validate(raw, "env.toml")
    return simulate(s, model=model(s.topology), loop=loop)


def test_dryden_sample_spectra_match_the_model():
    # 2^18 samples at 20 Hz (3.6 h): Welch with 4096-point segments averages ~127 of them, so a
    # band of a few bins has a relative standard error of a few per cent; 15 % is over 3 sigma.
    # Bands stop at 2 Hz, a tenth of the sampling rate, where aliasing of the exactly sampled
    # process adds under 1 %.
    tb = Turbulence(5.0, altitude=10.0, seed=3)
    dt, n = 0.05, 2 ** 18
    y = tb.sample(n, dt)
    f, P = scipy.signal.welch(y.T, fs=1 / dt, nperseg=4096)
    model_psd = 2 * np.pi * tb.spectrum(2 * np.pi * f)  # one-sided per Hz from per rad/s
    edges = np.geomspace(0.05, 2.0, 7)
    for k in range(3):
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            band = (f >= a) & (f < b)
            ratio = P[k, band].mean() / model_psd[k, band].mean()
            assert abs(ratio - 1) < 0.15, (k, a, b, ratio)
    # Intensities: the u and v correlation time L/V is 13 s, so 3.6 h holds ~1000 of them and
    # the sample RMS is within ~3 % (1 sigma); 10 % allows for it.
    np.testing.assert_allclose(y.std(axis=0), tb.intensities, rtol=0.10)


def test_dryden_parameters_are_the_low_altitude_model():
    # MIL-F-8785C at h = 10 m = 32.8 ft: L_w = h, L_u = h / (0.177 + 0.000823 h)^1.2,
    # sigma_w = 0.1 W20, sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4.
    tb = Turbulence(10.0, altitude=10.0)
    h = 10.0 / 0.3048
    base = 0.177 + 0.000823 * h
    np.testing.assert_allclose(tb.scales, [h / base ** 1.2 * 0.3048] * 2 + [10.0], rtol=1e-12)
    np.testing.assert_allclose(tb.intensities, [1.0 / base ** 0.4] * 2 + [1.0], rtol=1e-12)
    # Each spectrum integrates to its variance.
    w = np.linspace(0, 2000, 2_000_001)
    var = np.trapezoid(tb.spectrum(w), w, axis=1)
    np.testing.assert_allclose(var, np.square(tb.intensities), rtol=2e-3)


def test_gust_is_one_minus_cosine_and_wind_adds_up():
    g = Gust(start=1.0, duration=2.0, amplitude=(0.0, 3.0, 0.0))
    t = np.array([0.0, 1.0, 1.5, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(g.sample(t)[:, 1], [0, 0, 1.5, 3.0, 0, 0], atol=1e-15)
    w = Wind(steady=(1.0, 0.0, 0.0), gusts=(g,)).sample(t)
    np.testing.assert_allclose(w[:, 0], 1.0)
    np.testing.assert_allclose(w[3], [1.0, 3.0, 0.0])


def test_wind_forces_are_drag_of_the_air_relative_velocity():
    # Quadrotor: the model's -K v plus K w is -K (v - w). Load: 1/2 rho Cd pi r^2 |w-v|(w-v),
    # which at 1 m/s on a 0.5 m sphere with Cd = 0.47 is the 0.23 N.
    c = 0.5 * 1.225 * 0.47 * math.pi * 0.5 ** 2
    env = LawEnvironment(wind=True, quad_drag=((0.1, 0.2, 0.3),), quad_force_slots=((0, 1, 2),),
                         load_drag=c, load_body=3, load_force_slots=(3, 4, 5))
    vel = [9.0, 9.0, 9.0, 0.0, -1.0, 0.0]
    forces = dict(env_law.wind_forces(FLOAT, env, [1.0, 0.0, 2.0], vel, [(0.1, 0.2, 0.3)], c))
    assert forces[0] == pytest.approx(0.1) and forces[2] == pytest.approx(0.6)
    rel = np.array([1.0, 1.0, 2.0])
    np.testing.assert_allclose([forces[k] for k in (3, 4, 5)], c * np.linalg.norm(rel) * rel)
    assert c == pytest.approx(0.226, abs=0.001)


@pytest.mark.parametrize("d", [1, 2, 5])
def test_delay_line_gives_the_law_the_measurement_of_d_steps_ago(d):
    fields = {"psi": (0, ()), env_law.sensed_field("q"): (1, (12,))}
    line = env_law.DelayLine.of(fields, ["q"], d, [[-1.0] * 12])
    assert line.ring.shape == (d, 12)  # d rows of 12: never d * 12 values shifted per step
    memory = [0.0] * 13
    seen = []
    for k in range(12):
        line.advance(k, memory)
        seen.append(memory[1])  # what the law reads at step k
        memory[1:] = [float(k)] * 12  # what it measured at step k
    assert seen == [-1.0] * d + [float(k - d) for k in range(d, 12)]


def test_ideal_environment_tables_fly_exactly_the_ideal_flight():
    ideal = fly({})
    zero = fly({"sensors": {"sigma": {"position": [0.0] * 3}}, "wind": {"steady": [0, 0, 0]},
                "aero": {"load_drag_coefficient": 0.0}})
    np.testing.assert_array_equal(zero.states, ideal.states)


def test_fast_motors_and_no_noise_fly_the_ideal_flight():
    # tau -> 0: each step's lag factor 1 - exp(-h/tau) is 1 and the rotors reach their command;
    # only the round trip through rotor speeds, sqrt(f / k_f)^2 k_f, differs (1e-16 relative),
    # which the closed loop keeps at round-off over 4 s.
    ideal = fly({})
    fast = fly({"motors": {"time_constant": 1e-9}})
    assert np.abs(fast.states - ideal.states).max() < 1e-9


def test_rotor_lag_is_first_order_with_a_rate_limit():
    from slungload.control.rotors import mixer_matrix

    M = mixer_matrix(0.016)
    k_f = 3.43e-7
    p = {"q.k_f": k_f, "q.mixer": M.tolist(), "q.mixer_inverse": np.linalg.inv(M).tolist(),
         "q.f_min": 0.0, "q.f_max": 10.0}
    target = 2500.0
    U = M @ np.full(4, k_f * target ** 2)  # every rotor commanded to 2500 rpm
    h, tau = 0.01, 0.05
    alpha = 1 - math.exp(-h / tau)
    rpm = [2000.0] * 4
    for n in range(1, 31):
        _, rpm = env_law.lagged_rotors(FLOAT, U, rpm, p, "q", alpha, None)
        # Exact discretisation: the error decays as exp(-t / tau) at the sample times.
        np.testing.assert_allclose(rpm, target - 500.0 * math.exp(-n * h / tau), rtol=1e-12)
    _, rpm = env_law.lagged_rotors(FLOAT, U, [2000.0] * 4, p, "q", 1.0, 30.0)
    np.testing.assert_allclose(rpm, 2030.0, rtol=1e-15)  # the slew limit, not the command
    slow = fly({"motors": {"time_constant": 0.1}}).summary["rotors"]["quad1"]
    assert max(slow["peak_rpm"]) < max(slow["peak_command_rpm"])


@pytest.mark.parametrize("topology", ["two_quad", "three_quad"])
def test_compiled_and_python_loops_agree_with_every_imperfection(topology):
    # Same law, same seeded sequences: the two loops differ by round-off only (see the
    # ideal-flight test in test_closed_loop.py); noise and lag do not amplify it over 4 s.
    a = fly(EVERYTHING, loop="compiled", topology=topology)
    b = fly(EVERYTHING, loop="python", topology=topology)
    assert a.summary["loop"] == "compiled" and b.summary["loop"] == "python"
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-10)


def test_seeds_make_flights_reproducible_and_distinct():
    a, b = fly(EVERYTHING), fly(EVERYTHING)
    np.testing.assert_array_equal(a.states, b.states)
    other = copy.deepcopy(EVERYTHING)
    other["wind"]["turbulence"]["seed"] = 99
    assert np.abs(fly(other).states - a.states).max() > 1e-4


def test_steady_wind_pushes_the_formation_and_the_load_trails_downwind():
    # A 10 m/s wind blows east (+y); the default drag sphere (r = 0.05 m, C_d = 0.47) of the
    # 0.2 kg load feels F = rho C_d pi r^2 |w - v| (w - v) / 2 = 0.23 N at the 10.05 m/s
    # airspeed of the leader's 1 m/s north, so it hangs tilted by tan(a) = F / (m g) = 0.116
    # behind its two 1 m cables, L sin(a) = 0.115 m east of the quadrotors' midpoint (light
    # cables). Without load drag the offset is the quadrotors' own drag lag only: the difference
    # is the drag's. Over the last 2 s of an 8 s flight the load still swings about that place
    # (+-0.02 m), so 30 % is allowed.
    def offset(extra):
        c = fly({"wind": {"steady": [0.0, 10.0, 0.0]}, "simulation": {"duration": 8.0},
                 **extra}).columns
        return c["load.y"] - 0.5 * (c["quad1.y"] + c["quad2.y"])

    trail = (offset({"aero": {"load_drag_coefficient": 0.47}}) - offset({}))[-100:].mean()
    force = 0.5 * 1.225 * 0.47 * math.pi * 0.05 ** 2 * math.hypot(10.0, 1.0) * 10.0
    tilt = math.atan(force / (0.2 * 9.81))
    assert trail == pytest.approx(1.0 * math.sin(tilt), rel=0.3)


@pytest.mark.parametrize("extra, entry", [
    ({"wind": {"steady": [1.0, 2.0]}}, "wind.steady"),
    ({"wind": {"turbulence": {"altitude": 10.0}}}, "wind.turbulence.wind_speed_6m"),
    ({"wind": {"turbulence": {"wind_speed_6m": 5.0, "altitude": 5000.0}}},
     "wind.turbulence.altitude"),
    ({"wind": {"gust": [{"start": 1.0, "duration": 0.0, "amplitude": [1, 0, 0]}]}},
     "wind.gust[0].duration"),
    ({"wind": {"gusts": []}}, "wind.gusts"),
    ({"aero": {"load_drag_coefficient": -1.0}}, "aero.load_drag_coefficient"),
    ({"sensors": {"sigma": {"position": [-0.1, 0.0, 0.0]}}}, "sensors.sigma.position[0]"),
    ({"sensors": {"sigma": {"heading": [0.1, 0.0, 0.0]}}}, "sensors.sigma.heading"),
    ({"sensors": {"latency_steps": 1.5}}, "sensors.latency_steps"),
    ({"motors": {"time_constant": math.nan}}, "motors.time_constant"),
    ({"motors": {"rate_limit": 0.0}}, "motors.rate_limit"),
])
def test_bad_environment_tables_name_the_entry(extra, entry):
    with pytest.raises(UserError) as info:
        validate({**BASE, **extra}, "env.toml")
    assert info.value.source == "env.toml" and info.value.entry == entry


def test_flights_differing_in_numbers_share_one_compiled_kernel():
    # Gains, rotor lag and wind are parameters of the generated law, not constants in it: a
    # second flight with other numbers reuses the first one's kernel and still matches the
    # Python loop (it would not if a number of the first flight had been baked into the C).
    from slungload.flight import kernel
    from slungload.flight.setup import prepare

    a = copy.deepcopy({**BASE, **EVERYTHING})
    b = copy.deepcopy(a)
    b["motors"]["time_constant"] = 0.08
    b["wind"]["steady"] = [-2.0, 0.5, 0.3]
    b["lqt"] = {"q_long": [2.0, 900.0], "q_late": [3.0, 2.0]}
    m = model("two_quad")
    sa, sb = (prepare(validate(raw, "k.toml"), model=m) for raw in (a, b))
    assert kernel.compiled_kernel(sa.law, m) is kernel.compiled_kernel(sb.law, m) is not None
    s = validate(b, "k.toml")
    compiled, python = (simulate(s, model=m, loop=lp) for lp in ("compiled", "python"))
    np.testing.assert_allclose(compiled.states, python.states, rtol=0, atol=1e-10)


def test_shaping_filter_transition_is_the_matrix_exponential():
    # Closed forms of expm(A dt) for the simple (u) and double (v, w) pole of the filters.
    import scipy.linalg

    from slungload.atmosphere import _shaping_filter, _transition

    for first_order in (True, False):
        for tau, dt in ((13.5, 0.01), (0.4, 0.05), (2.0, 1.0)):
            A, _ = _shaping_filter(tau, first_order)
            np.testing.assert_allclose(_transition(tau, dt, first_order),
                                       scipy.linalg.expm(A * dt), rtol=1e-12, atol=1e-15)
