"""The command surface (issue 13, issue 11 item 7): ``--config`` on every command that takes plant,
environment or design options; one meaning per option name across commands; the Coulomb smoothing
velocity as an option; ``rfob adapt`` on a custom scenario; the vertical scenario's friction limit cycle.
"""

import json
import re

import pytest
import typer

from helpers import cli as run
from helpers import one_error, synthetic_log
from rfob_cli.cli.app import app


def _one_error(result, pattern):
    one_error(result, pattern, "stderr")


def _log(tmp_path):
    # the suite's closed-form log (free motion, then contact), with its phase column
    t, x, cur, contact, _ = synthetic_log()
    log = tmp_path / "log.csv"
    with open(log, "w") as fh:
        fh.write("t,x,current,phase\n")
        for row in zip(t.tolist(), x.tolist(), cur.tolist(), contact.tolist()):
            fh.write(f"{row[0]!r},{row[1]!r},{row[2]!r},{'contact' if row[3] else 'free'}\n")
    return log


def _toml(tmp_path, text, name="c.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


# ------------------------------------------------------------------ --config on every command

# command -> (extra args, a key = value the file gives, the JSON path that shows it, the value there,
#             a flag that overrides it and the value it gives, a bad value for the key and its message)
CASES = {
    "stability": ([], "mass = 0.05", ("loop", "mass_kg"), 0.05, ["--mass", "0.04"], 0.04,
                  "mass = -1", r"must be a finite number > 0 kg, got -1"),
    "sensitivity": ([], "alpha = 2", ("result", "results", 0, "alpha"), 2.0, ["--alpha", "3"], 3.0,
                    "alpha = 2e9", r"must be in \[0.001, 1000\]"),
    "sweep": (["--points", "3"], 'k-env = "1e3:1e4"', ("result", "k_env", -1), 1e4, ["--k-env", "1e3:1e5"], 1e5,
              'k-env = "0:1"', r"expected finite 0 < LO <= HI"),
    "adapt": (["--no-compare", "--duration", "6.5"], "true-k-env = 3e4",
              ("result", "scenario", "parameters", "environment", "stiffness_n_per_m"), 3e4,
              ["--true-k-env", "2.5e4"], 2.5e4, "true-k-env = -3", r"-3.0 is invalid: allowed >= 0"),
    "design": ([], "mass = 0.05", ("loop", "mass_kg"), 0.05, ["--mass", "0.04"], 0.04,
               "mass = 1e9", r"must be in \[0.0001, 10000\] kg"),
    "simulate": (["--duration", "0.05"], "mass = 0.05", ("loop", "mass_kg"), 0.05, ["--mass", "0.04"], 0.04,
                 "gv = 0.5", r"must be in \[1, 1e\+07\] rad/s"),
    "check-bounds": (["--alpha-g", "342.9"], "c-f = 2.2901", ("loop", "c_f_per_kg"), 2.2901, ["--c-f", "2"], 2.0,
                     "c-f = 1e20", r"must be in"),
}


def _at(doc, path):
    for part in path:
        doc = doc[part]
    return doc


@pytest.mark.parametrize("command", sorted(CASES))
def test_config_value_is_used_and_a_flag_overrides_it(tmp_path, command):
    extra, line, path, value, flag, flag_value, _, _ = CASES[command]
    f = _toml(tmp_path, line + "\n")
    r = run(command, *extra, "--config", f, "--json")
    assert r.exit_code in (0, 1), r.output
    assert _at(json.loads(r.stdout), path) == pytest.approx(value)
    r = run(command, *extra, "--config", f, *flag, "--json")
    assert r.exit_code in (0, 1), r.output
    assert _at(json.loads(r.stdout), path) == pytest.approx(flag_value)


@pytest.mark.parametrize("command", sorted(CASES))
def test_bad_config_value_names_the_file_and_the_key(tmp_path, command):
    extra, *_, bad, message = CASES[command]
    f = _toml(tmp_path, bad + "\n")
    key = bad.split(" =")[0]
    _one_error(run(command, *extra, "--config", f), rf"^rfob: error: --config: key '{key}' in .*c\.toml: {message}")


@pytest.mark.parametrize("command", ["stability", "sensitivity", "sweep", "adapt"])
def test_unknown_config_key_names_the_file(tmp_path, command):
    f = _toml(tmp_path, "colour = 1\n")
    _one_error(run(command, "--config", f), r"--config: unknown key 'colour' in .*c\.toml; known keys: ")


def test_stability_config_delay_must_be_an_integer(tmp_path):
    f = _toml(tmp_path, "delay = 2.5\n")
    _one_error(run("stability", "--config", f), r"--config: key 'delay' in .*c\.toml: 2.5 is invalid: allowed an integer")


def test_sweep_config_points_and_single_value(tmp_path):
    f = _toml(tmp_path, 'env = "stiff"\nk-env = 5e3\n')
    _one_error(run("sweep", "--config", f), r"--config: key 'k-env' in .*c\.toml: a single value leaves nothing")
    f = _toml(tmp_path, "points = 0\n", "p.toml")
    _one_error(run("sweep", "--config", f), r"--config: key 'points' in .*p\.toml: must be an integer in \[1, 1e7\]")


def test_objective_is_a_text_key(tmp_path):
    # it was rejected as "must be a number" before
    f = _toml(tmp_path, 'objective = "paper"\n')
    doc = json.loads(run("design", "--config", f, "--json").stdout)
    assert doc["result"]["inputs"]["objective"]["name"] == "paper"
    assert doc["loop"] == json.loads(run("design", "--objective", "paper", "--json").stdout)["loop"]


# ------------------------------------------------------------------ one meaning per option name

# option -> what its help must say, in every command that has it (unit, and the words of its meaning)
MEANING = {
    "--scheduler": ("Dask", "bit-identical"),
    "--mass": ("[kg]", "M_m"),
    "--true-mass": ("[kg]", "True"),
    "--thrust": ("[N/A]", "K_F"),
    "--true-thrust": ("[N/A]", "True"),
    "--gv": ("[rad/s]", "g_v"),
    "--k-env": ("[N/m]", "K_env"),
    "--d-env": ("[N s/m]", "D_env"),
    "--true-k-env": ("[N/m]", "True K_env"),
    "--true-d-env": ("[N s/m]", "True D_env"),
    "--g-dob": ("[rad/s]", "g_DOB"),
    "--g-rfob": ("[rad/s]", "RFOB"),
    "--c-f": ("[1/kg]", "C_f"),
    "--alpha": ("alpha",),
    "--ts": ("[s]", "ample time"),
    "--duration": ("[s]", "Simulated time"),
    "--viscous": ("[N s/m]", "True viscous"),
    "--coulomb": ("[N]", "True Coulomb"),
    "--coulomb-velocity": ("[m/s]", "v_s", "[1e-6, 1]"),
    "--coulomb-velocity-hat": ("[m/s]", "v_s", "RFOB", "[1e-6, 1]"),
    "--current-limit": ("[A]",),
    "--kp": ("[1/s^2]", "K_P"),
    "--kv": ("[1/s]", "K_V"),
    "--noise-std": ("[m]",),
    "--encoder-resolution": ("[m]",),
    "--amplitude": ("[N]",),
    "--gap": ("[m]", "gap to the wall"),
    "--design": ("JSON", "rfob design --json"),
    "--config": ("TOML",),
    "--objective": ("fast", "paper"),
    "--min-damping": ("damping",),
    "--env": ("damping, stiff or stiff-damping",),
}


def _commands():
    group = typer.main.get_group(app)
    return {name: cmd for name, cmd in group.commands.items()}


def _options(cmd):
    # (typer vendors click: its Option is not click.Option, so by the parameter's kind)
    return {opt: p for p in cmd.params if p.param_type_name == "option" and not p.hidden for opt in p.opts}


def test_the_introspection_sees_every_command_and_option():
    commands = _commands()
    assert {"design", "check-bounds", "export", "simulate", "adapt", "stability", "sensitivity", "sweep",
            "identify"} <= set(commands)
    assert {"--mass", "--true-k-env", "--coulomb-velocity", "--config"} <= set(_options(commands["simulate"]))
    assert "--k-env" not in _options(commands["adapt"])  # hidden: the deprecated alias


def test_every_shared_option_means_the_same_in_every_command():
    seen, problems = {}, []
    for name, cmd in _commands().items():
        for opt, param in _options(cmd).items():
            seen.setdefault(opt, []).append(name)
            for word in MEANING.get(opt, ()):
                if word not in (param.help or ""):
                    problems.append(f"{name} {opt}: help lacks {word!r}: {param.help!r}")
    assert not problems, "\n".join(problems)
    # every option two commands share is in the table (a new shared option gets its meaning written down)
    shared = {opt for opt, names in seen.items() if len(names) > 1} - {"--json", "--csv", "--plot", "--help"}
    missing = sorted(shared - set(MEANING) - {
        "--beta", "--xi", "--eta", "--gamma", "--settling-time", "--bandwidth", "--delay", "--discretization",
        "--viscous-hat", "--coulomb-hat", "--ideal-velocity", "--points", "--require", "--ideal", "--alpha-g",
        "--reference", "--period", "--ramp-time", "--seed", "--runs", "--vary", "--range", "--substeps"})
    assert not missing, f"shared options without a meaning in MEANING: {missing}"


def test_design_is_the_design_file_everywhere():
    for name, cmd in _commands().items():
        opts = _options(cmd)
        if "--design" in opts:
            assert not opts["--design"].is_flag, f"{name} --design is a flag"
        assert "--design-file" not in opts, f"{name} shows --design-file"


def test_k_env_is_assumed_and_true_k_env_is_simulated():
    # --k-env/--d-env: the environment a design assumes; the simulated one is --true-k-env/--true-d-env
    for name, cmd in _commands().items():
        opts = _options(cmd)
        for opt in ("--k-env", "--d-env"):
            if opt in opts:
                assert "true" not in (opts[opt].help or "").lower(), f"{name} {opt}: {opts[opt].help}"
    assert {"--true-k-env", "--true-d-env"} <= set(_options(_commands()["simulate"]))
    assert {"--true-k-env", "--true-d-env"} <= set(_options(_commands()["adapt"]))


def test_identify_design_file_and_redesign(tmp_path):
    r = run("identify", tmp_path / "log.csv", "--design", "--json")
    _one_error(r, r"--design: takes the design file FILE\.json .* use --redesign")
    design = tmp_path / "d.json"
    design.write_text(run("design", "--json").stdout)
    log = _log(tmp_path)
    new = run("identify", log, "--design", design, "--current-hold", "sampled", "--json")
    old = run("identify", log, "--design-file", design, "--current-hold", "sampled", "--json")
    assert new.stdout == old.stdout and json.loads(new.stdout)["result"]["options"]["thrust_n_per_a"] == 0.5
    assert "--design-file is deprecated: use --design FILE" in old.stderr and "deprecated" not in new.stderr


def test_adapt_k_env_is_a_deprecated_alias_of_true_k_env():
    old = run("adapt", "--k-env", "3e4", "--no-compare", "--duration", "6.5", "--json")
    new = run("adapt", "--true-k-env", "3e4", "--no-compare", "--duration", "6.5", "--json")
    strip = lambda d: {k: v for k, v in d["result"].items() if k not in ("adaptive",)}  # noqa: E731
    assert strip(json.loads(old.stdout)) == strip(json.loads(new.stdout))
    assert "adapt --k-env is deprecated: the true environment is --true-k-env" in old.stderr
    r = run("adapt", "--k-env", "3e4", "--true-k-env", "2e4")
    assert r.exit_code == 2 and "--k-env: the old spelling of --true-k-env" in r.stderr
    # a usage error is one line on its own: the deprecation is said only with an answer (found by the fuzz suite)
    r = run("adapt", "--k-env", "0", "--duration", "0.3")
    assert r.exit_code == 2
    assert r.stderr.splitlines() == [
        "rfob: error: --duration: the run ends at 0.3 s, before contact at 5.5 s (approach-start + gap/approach-speed)"]


# ------------------------------------------------------------------ Coulomb smoothing velocity

def test_simulate_coulomb_velocity_reaches_plant_and_loop():
    doc = json.loads(run("simulate", "--duration", "0.05", "--coulomb", "0.1", "--coulomb-velocity", "2e-3",
                         "--coulomb-velocity-hat", "5e-3", "--json").stdout)
    assert doc["result"]["plant"]["coulomb_smoothing_m_per_s"] == 2e-3
    assert doc["loop"]["coulomb_smoothing_hat_m_per_s"] == 5e-3
    default = json.loads(run("simulate", "--duration", "0.05", "--json").stdout)
    assert default["result"]["plant"]["coulomb_smoothing_m_per_s"] == 1e-3
    assert default["loop"]["coulomb_smoothing_hat_m_per_s"] == 1e-3


def test_coulomb_velocity_changes_the_run():
    a = json.loads(run("simulate", "--duration", "0.2", "--gap", "1e-3", "--coulomb", "0.2", "--json").stdout)
    b = json.loads(run("simulate", "--duration", "0.2", "--gap", "1e-3", "--coulomb", "0.2",
                       "--coulomb-velocity", "0.1", "--json").stdout)
    assert a["result"]["metrics"] != b["result"]["metrics"]


@pytest.mark.parametrize("args, option", [
    (["simulate", "--coulomb-velocity", "5"], "--coulomb-velocity"),
    (["simulate", "--coulomb-velocity-hat", "1e-9"], "--coulomb-velocity-hat"),
    (["export", "--coulomb-velocity-hat", "2"], "--coulomb-velocity-hat"),
    (["adapt", "--coulomb-velocity", "0"], "--coulomb-velocity"),
])
def test_coulomb_velocity_range(args, option):
    _one_error(run(*args), rf"^rfob: error: {option}: must be (in \[1e-06, 1\] m/s|a finite number > 0 m/s)")


def test_export_coulomb_velocity_hat_in_the_controller():
    doc = json.loads(run("export", "--coulomb-hat", "0.1", "--coulomb-velocity-hat", "4e-3").stdout)
    assert doc["loop"]["coulomb_smoothing_hat_m_per_s"] == 4e-3


def test_identify_coulomb_velocity_reaches_the_options(tmp_path):
    log = _log(tmp_path)
    base = ["identify", log, "--thrust", "0.5", "--nominal-mass", "0.025", "--current-hold", "sampled", "--json"]
    opts = json.loads(run(*base).stdout)["result"]["options"]
    assert opts["coulomb_smoothing_m_per_s"] == 1e-3
    f = _toml(tmp_path, "coulomb-velocity = 3e-3\n")
    opts = json.loads(run(*base, "--config", f).stdout)["result"]["options"]
    assert opts["coulomb_smoothing_m_per_s"] == 3e-3
    opts = json.loads(run(*base, "--config", f, "--coulomb-velocity", "2e-3").stdout)["result"]["options"]
    assert opts["coulomb_smoothing_m_per_s"] == 2e-3
    f = _toml(tmp_path, "coulomb-velocity = 3\n", "bad.toml")
    _one_error(run(*base, "--config", f), r"--config: key 'coulomb-velocity' in .*bad\.toml: must be in \[1e-06, 1\]")


# ------------------------------------------------------------------ adapt on the user's own axis

CUSTOM = """\
scenario = "horizontal"
true-mass = 2.5
mass = 2.0
viscous = 3.0
coulomb = 0.5
coulomb-velocity = 2e-3
true-k-env = 1e4
true-d-env = 8
alpha = 2
g-dob = 400
c-f = 1.0
duration = 12
gap = 0.01
approach-start = 4.5
approach-speed = 0.02
"""


def test_adapt_custom_scenario_is_named_with_its_parameters(tmp_path):
    f = _toml(tmp_path, CUSTOM)
    r = run("adapt", "--config", f, "--no-compare", "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    sc = doc["result"]["scenario"]
    assert sc["name"] == "custom" and sc["based_on"] == "horizontal" and doc["result"]["adaptive"]["scenario"] == "custom"
    assert {"true-mass", "coulomb-velocity", "gap", "approach-speed"} <= set(sc["changed"])
    p = sc["parameters"]
    assert p["plant"] == {"mass_kg": 2.5, "thrust_coefficient_n_per_a": 0.5, "viscous_friction_n_s_per_m": 3.0,
                          "coulomb_friction_n": 0.5, "coulomb_smoothing_m_per_s": 2e-3, "external_force_n": 0.0}
    assert p["environment"]["stiffness_n_per_m"] == 1e4 and p["environment"]["damping_n_s_per_m"] == 8.0
    assert (p["initial_mass_kg"], p["alpha"], p["g_rad_s"], p["force_gain_per_kg"]) == (2.0, 2.0, 400.0, 1.0)
    assert p["identification"]["coulomb_smoothing_m_per_s"] == 2e-3  # the model's v_s follows the plant's
    assert p["waypoints_time_s"] == [0.0, 4.5, 5.05] and p["waypoints_position_m"] == [-0.01, -0.01, 0.001]
    contact = doc["result"]["adaptive"]["contact_times_s"][0]
    assert 4.5 + 0.01 / 0.02 <= contact < 5.2  # the wall at the end of the ramp, reached with the PD's lag
    text = run("adapt", "--config", f, "--no-compare").stdout
    assert "Scenario: custom (horizontal with --alpha" in text


def test_adapt_preset_unchanged_is_named_as_the_preset():
    doc = json.loads(run("adapt", "--scenario", "vertical", "--no-compare", "--json").stdout)
    assert doc["result"]["scenario"]["name"] == "vertical" and doc["result"]["scenario"]["changed"] == []


def test_adapt_vertical_mass_moves_gravity_and_its_compensation():
    doc = json.loads(run("adapt", "--scenario", "vertical", "--true-mass", "1.0", "--mass", "0.9",
                         "--no-compare", "--json").stdout)
    p = doc["result"]["scenario"]["parameters"]
    assert p["plant"]["external_force_n"] == pytest.approx(9.80665)
    assert p["initial_disturbance_hat_n"] == pytest.approx(-0.9 * 9.80665)


@pytest.mark.parametrize("text, pattern", [
    ("g-dob = -3", r"--config: key 'g-dob' in .*c\.toml: must be a finite number > 0 rad/s"),
    ("mass = 1e5", r"--config: key 'mass' in .*c\.toml: must be in \[0.0001, 10000\] kg"),
    ("ts = 0", r"--config: key 'ts' in .*c\.toml: 0.0 is invalid: allowed > 0"),
    ("substeps = 2.5", r"--config: key 'substeps' in .*c\.toml: 2.5 is invalid: allowed an integer"),
    ('scenario = "diagonal"', r"--config: key 'scenario' in .*c\.toml: must be horizontal or vertical"),
    ('env = "soft"', r"--config: key 'env' in .*c\.toml: 'soft' is invalid"),
    ("gap = 2", r"--config: key 'gap' in .*c\.toml: 2.0 is invalid: allowed <= 1"),
    ("approach-speed = 0", r"--config: key 'approach-speed' in .*c\.toml: 0.0 is invalid: allowed > 0"),
    ("duration = 5", r"--config: key 'duration' in .*c\.toml: the run ends at 5 s, before contact at 5.5 s"),
    ("excitation-duration = 5", r"--config: key 'excitation-duration' in .*c\.toml: the excitation ends at 5 s"),
    ("k-env = 3", r"--config: unknown key 'k-env' in .*c\.toml"),
    ('scenario = "vertical"\ngap = 0.01', r"--config: key 'gap' in .*c\.toml: shapes the horizontal"),
])
def test_adapt_custom_scenario_is_validated(tmp_path, text, pattern):
    _one_error(run("adapt", "--config", _toml(tmp_path, text + "\n")), pattern)


@pytest.mark.parametrize("args, pattern", [
    (["--ts", "0.01"], r"^rfob: error: --g-dob: 500.0 is invalid: allowed <= 0.5/Ts = 50 rad/s .* reduce --ts\)$"),
    (["--scenario", "vertical", "--excitation-duration", "0.2"],
     r"^rfob: error: --excitation-duration: 0.2 is invalid: allowed >= 0.5 \(the 0.25 s fade-in and fade-out\)$"),
    (["--excitation-start", "3"], r"--excitation-start: the excitation ends at 7 s, after the approach starts at 4 s"),
])
def test_adapt_cross_checks_name_options(args, pattern):
    _one_error(run("adapt", *args), pattern)


def test_approach_path_api():
    from rfob_cli import ParameterError, approach_path

    assert approach_path(0.015, 4.0, 0.01) == ((0.0, 4.0, 5.6), (-0.015, -0.015, 0.001))
    with pytest.raises(ParameterError, match=r"speed_m_per_s: 0 is invalid: allowed > 0"):
        approach_path(0.01, 1.0, 0)
    with pytest.raises(ParameterError, match=r"gap_m: 0 is invalid: allowed > 0"):
        approach_path(0, 1.0, 0.01)


# ------------------------------------------------------------------ the vertical scenario's limit cycle

def test_vertical_limit_cycle_is_named_with_its_numbers():
    r = run("adapt", "--scenario", "vertical", "--json")
    assert r.exit_code == 1
    doc = json.loads(r.stdout)
    cycle = doc["result"]["limit_cycle"]
    assert cycle["amplitude_p2p_n"] == pytest.approx(0.1003, abs=5e-4)
    assert cycle["frequency_hz"] == pytest.approx(20.5, abs=0.5)
    assert abs(cycle["mean_error_n"]) < 1e-3 and cycle["band_n"] == pytest.approx(0.04)
    assert cycle["amplitude_p2p_n"] > 2 * cycle["band_n"]
    assert cycle["coulomb_friction_n"] == 0.3 and cycle["coulomb_velocity_m_per_s"] == 1e-3
    assert cycle["settling_time_without_coulomb_s"] < 1 and cycle["oscillation_without_coulomb_n"] < 0.01
    assert doc["reasons"][0] == "the adaptive run does not settle (2 % band)"
    assert doc["reasons"][1].startswith("the residual oscillation of 0.1003 N peak-to-peak")
    text = run("adapt", "--scenario", "vertical", "--no-compare")
    assert text.exit_code == 1
    assert "finding: the residual oscillation of 0.1003 N peak-to-peak" in text.stdout
    assert "Coulomb-friction limit cycle" in text.stdout


def test_vertical_without_coulomb_settles_and_has_no_cycle():
    r = run("adapt", "--scenario", "vertical", "--coulomb", "0", "--no-compare", "--json")
    assert r.exit_code == 0
    assert json.loads(r.stdout)["result"]["limit_cycle"] is None


def test_limit_cycle_scales_with_coulomb_friction():
    def p2p(kc):
        return json.loads(run("adapt", "--scenario", "vertical", "--coulomb", kc, "--no-compare",
                              "--json").stdout)["result"]["metrics"]["oscillation_amplitude_n"]

    assert p2p("0.25") < p2p("0.3") < p2p("0.4")


def test_friction_limit_cycle_api_is_none_for_other_failures():
    from dataclasses import replace

    from rfob_cli import friction_limit_cycle, response_metrics, run_adaptive, scenario_horizontal, \
        scenario_vertical

    # settled: nothing to explain
    assert friction_limit_cycle(run_adaptive(scenario_horizontal(design_objective="paper"))) is None
    # not settled, but off the reference (the plant never identified: gravity compensated with M_0):
    # not a friction limit cycle
    result = run_adaptive(scenario_vertical(identify_plant=False))
    m = response_metrics(result)
    assert not m.settled and abs(m.steady_state_error_n) > 0.04
    assert friction_limit_cycle(result, m) is None
    # no Coulomb friction to blame
    sc = scenario_vertical()
    result = run_adaptive(replace(sc, plant=replace(sc.plant, coulomb_friction_n=0.0), identify_plant=False))
    assert not response_metrics(result).settled and friction_limit_cycle(result) is None


def test_the_example_config_runs_and_the_readme_shows_it():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    r = run("adapt", "--config", root / "examples" / "adapt_own_axis.toml", "--json")
    assert r.exit_code == 0, r.stderr
    res = json.loads(r.stdout)["result"]
    assert res["scenario"]["name"] == "custom" and res["scenario"]["parameters"]["plant"]["mass_kg"] == 1.2
    assert res["metrics"]["settling_time_s"] == pytest.approx(0.735, abs=0.01)  # README: 0.74 s
    assert not res["comparison"]["fixed"]["settled"]
    readme = (root / "README.md").read_text(encoding="utf-8")
    assert "rfob adapt --config examples/adapt_own_axis.toml" in readme
    assert "0.1003 N" in readme  # the vertical finding, as test_vertical_limit_cycle_is_named_with_its_numbers


def test_simulate_config_holds_the_true_plant_and_friction(tmp_path):
    f = _toml(tmp_path, 'true-mass = 0.03\ncoulomb = 0.1\ncoulomb-velocity = 2e-3\ntrue-k-env = 7000\n'
                        'contact = "bilateral"\n')
    doc = json.loads(run("simulate", "--config", f, "--duration", "0.05", "--json").stdout)
    plant, env = doc["result"]["plant"], doc["result"]["environment"]
    assert (plant["mass_kg"], plant["coulomb_friction_n"], plant["coulomb_smoothing_m_per_s"]) == (0.03, 0.1, 2e-3)
    assert env["stiffness_n_per_m"] == 7000 and env["contact"] == "bilateral"
    assert doc["loop"]["k_env_n_per_m"] == 6500  # the design's assumed K_env is not the true one
    doc = json.loads(run("simulate", "--config", f, "--true-mass", "0.04", "--duration", "0.05", "--json").stdout)
    assert doc["result"]["plant"]["mass_kg"] == 0.04
    # with a design file: the true plant may come from the file, the design may not
    design = tmp_path / "d.json"
    design.write_text(run("design", "--json").stdout)
    doc = json.loads(run("simulate", "--design", design, "--config", f, "--duration", "0.05", "--json").stdout)
    assert doc["result"]["plant"]["mass_kg"] == 0.03
    _one_error(run("simulate", "--design", design, "--config", _toml(tmp_path, "mass = 0.03\n", "m.toml")),
               r"--design: give the design file or the design options, not both")
    _one_error(run("simulate", "--config", _toml(tmp_path, "viscous = -1\n", "v.toml")),
               r"^rfob: error: --config: key 'viscous' in .*v\.toml: -1 is invalid: allowed >= 0")


def test_export_config_holds_the_drive_and_friction_model(tmp_path):
    f = _toml(tmp_path, "current-limit = 3\ncoulomb-velocity-hat = 2e-3\n")
    doc = json.loads(run("export", "--config", f).stdout)
    assert doc["loop"]["current_limit_a"] == 3 and doc["loop"]["coulomb_smoothing_hat_m_per_s"] == 2e-3
    doc = json.loads(run("export", "--config", f, "--current-limit", "4").stdout)
    assert doc["loop"]["current_limit_a"] == 4
    _one_error(run("export", "--config", _toml(tmp_path, "coulomb-hat = -3\n", "h.toml")),
               r"--config: key 'coulomb-hat' in .*h\.toml: -3 is invalid: allowed a finite number >= 0")
