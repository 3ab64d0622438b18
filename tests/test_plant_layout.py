"""The kernels' packed layouts: every index constant names its field, and the layouts agree with the
packing code (a newcomer who adds a field in the wrong place gets a failing test, not wrong physics)."""


from magnav_gym.envs import core
from magnav_gym.params import profile
from magnav_gym.physics import plant as P
from magnav_gym.physics.contact import REGIME_NAMES, REST, ROLL, ROLL_SLIP, SLIDE
from magnav_gym.physics.reference import REFERENCE_FIELDS, SHAPE0, SINE0


def _check(prefix, fields, module=P):
    for i, name in enumerate(fields):
        const = f"{prefix}_{name.upper()}"
        assert getattr(module, const) == i, f"{const} should be {i} ({name!r})"
    n_consts = [k for k in vars(module) if k.startswith(prefix + "_") and isinstance(getattr(module, k), int)
                and k[len(prefix) + 1:].lower() in {f.lower() for f in fields}]
    assert len(n_consts) == len(fields)


def test_every_index_constant_names_its_field():
    _check("S", P.STATE_FIELDS)
    _check("D", P.DIAG_FIELDS)
    _check("P", P.PARAM_FIELDS)


def test_pack_params_writes_each_field_by_name():
    p = profile("P")
    packed = P.pack_params(p, 3e-6)
    assert packed.shape == (len(P.PARAM_FIELDS),)
    assert packed[P.P_MASS] == p.mo.mass and packed[P.P_RADIUS] == p.mo.radius
    assert packed[P.P_WEIGHT] == p.weight and packed[P.P_DEPTH] == p.magnet.depth
    assert packed[P.P_K_R0] == p.contact.rolling_k0 and packed[P.P_X_KM] == p.drive.torque_constant_x
    assert packed[P.P_N_LIMIT] == 3e-6 and packed[P.P_TH_RATIO] == 1.0 / p.drive.gear_ratio_theta


def test_reference_row_layout():
    assert REFERENCE_FIELDS[0] == "offset" and REFERENCE_FIELDS[SINE0] == "amplitude_0"
    assert REFERENCE_FIELDS[SHAPE0] == "shape0_kind"


def test_one_regime_enumeration():
    assert (REST, SLIDE, ROLL, ROLL_SLIP) == (0, 1, 2, 3)
    assert REGIME_NAMES[ROLL] == "roll" and REGIME_NAMES[SLIDE] == "slide"
    # the stored state and the reported regime agree, frame after frame, while the MO rests and rolls
    p = profile("P")
    s = P.initial_state(p, 1, x_m0=0.009)  # magnet 9 mm ahead: the MO rolls toward it
    seen = set()
    for _ in range(30):
        s, d = P.plant_step(s, [0.009, 0.0], p)
        assert s[0, P.S_REGIME] == d[0, P.D_REGIME]
        seen.add(int(d[0, P.D_REGIME]))
    assert ROLL in seen


def test_core_output_columns_are_distinct():
    cols = [v for k, v in vars(core).items() if k.startswith("_O_") and k != "_O_N"]
    assert sorted(cols) == list(range(core._O_N))
