import tomllib
from dataclasses import fields

import pytest

from fleetctl.config import ConfigError, VehicleConfig, config_from_mapping, default_config, load_config
from fleetctl.config.schema import SECTIONS


def write(tmp_path, text):
    path = tmp_path / "fleet.toml"
    path.write_text(text)
    return path


def test_defaults_are_table_5_1():
    c = default_config()
    assert (c.swarm.a, c.swarm.b, c.swarm.c, c.swarm.k_h, c.swarm.h_des) == (0.1, 1.5, 50.0, 1.0, 5.0)
    assert (c.track.k_p, c.track.beta, c.track.gamma, c.yaw.rho, c.yaw.v_th) == (0.05, 4.0, 50.0, 1.0, 0.5)
    assert c.mission.rate_hz == 20.0 and c.vehicle_ids == ("v0", "v1", "v2", "v3")
    assert c.sim.gnss_sigma_h == 0.05 and c.sim.uwb_sigma_m == 0.05 and c.sim.uwb_nlos_prob == 0.02


def test_a_full_fleet_file_loads(tmp_path):
    path = write(
        tmp_path,
        """
[mission]
rate_hz = 20
end_action = "hold"

[[vehicles]]
id = "a1"
url = "udpin://0.0.0.0:14541"
laser = "socket://127.0.0.1:7001"
uwb = "socket://127.0.0.1:7101"
uwb_node = 1

[[vehicles]]
id = "a2"
url = "udpin://0.0.0.0:14542"
uwb_node = 2

[target]
uwb_node = 9

[swarm]
a = 0.2
h_des = 8

[sim]
gnss = "standard"
""",
    )
    c = load_config(path)
    assert c.mission.end_action == "hold" and c.vehicle_ids == ("a1", "a2")
    assert c.vehicles[0].laser == "socket://127.0.0.1:7001" and c.vehicles[1].laser == "mavlink"
    assert c.swarm.a == 0.2 and c.swarm.h_des == 8.0 and c.swarm.b == 1.5
    assert c.sim.gnss_sigma_h == 1.0


@pytest.mark.parametrize(
    "text, message",
    [
        ("[swarm]\na = -0.1\n", "[swarm] a: expected a number > 0, got -0.1"),
        ("[swarm]\nh_des = 0\n", "[swarm] h_des: expected a number > 0, got 0.0"),
        ('[swarm]\nk_h = "fast"\n', "[swarm] k_h: expected a number, got 'fast'"),
        ("[swarm]\nd = 1\n", "[swarm]: unknown key 'd'; expected one of a, b, c, h_des, k_h, k_s, law, spacing_m"),
        ("[swarms]\n", "unknown section [swarms]"),
        ('[mission]\nend_action = "crash"\n', "[mission] end_action: expected one of hold, land, got 'crash'"),
        ('[safety]\non_geofence = "continue"\n', "[safety] on_geofence: expected one of hold, land, got 'continue'"),
        ("[safety]\non_link_loss = 1\n", "[safety] on_link_loss: expected a string, got 1"),
        ('[safety]\non_low_battery = "hold"\n', "[safety] on_low_battery: expected one of land, land_all, got 'hold'"),
        ('[mission]\nforward_url = "qgc"\n', "[mission] forward_url: expected a MAVSDK connection URL"),
        ('[[vehicles]]\nid = "x"\n', "[[vehicles]] #1 (x): url: expected a MAVSDK connection URL"),
        (
            '[[vehicles]]\nid = "x"\nurl = "udpin://0.0.0.0:1"\n[[vehicles]]\nid = "x"\nurl = "udpin://0.0.0.0:2"\n',
            "id 'x' appears 2 times",
        ),
        (
            '[target]\nuwb_node = 1\n[[vehicles]]\nid = "x"\nurl = "udpin://0.0.0.0:1"\nuwb_node = 1\n',
            "is also a vehicle's uwb_node",
        ),
        ("[swarm]\na = 2.0\n", "[swarm] b: expected b > a"),
        ("[track]\nmin_vehicles = 2\n", "[track] min_vehicles: expected an integer >= 3, got 2"),
        ("[sim]\nuwb_nlos_prob = 1.5\n", "[sim] uwb_nlos_prob: expected a probability in [0, 1], got 1.5"),
        ("not toml [", "not valid TOML"),
        ("[preflight]\nlisten_s = 0\n", "[preflight] listen_s: expected a number > 0, got 0.0"),
        ('[preflight]\nmin_fix = "2d"\n', "[preflight] min_fix: expected one of 3d, dgps, rtk_fixed, rtk_float"),
        (
            "[preflight]\ncom_obl_rc_act = [4, 9]\n",
            "[preflight] com_obl_rc_act: expected a list of integers in 0..7 (COM_OBL_RC_ACT), got [4, 9]",
        ),
        ('[preflight]\nnav_dll_act = ["hold"]\n', "[preflight] nav_dll_act: expected a list of integers, got ['hold']"),
        ("[preflight]\ncom_of_loss_t_min_s = 2.0\n", "com_of_loss_t_min_s: expected <= com_of_loss_t_max_s"),
    ],
)
def test_bad_files_name_the_file_the_key_and_what_was_expected(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(str(path))
    assert message in str(err.value)


def test_action_keys_load_as_their_enums_and_print_as_the_strings_they_were(tmp_path):
    import json

    from fleetctl.config.actions import BatteryAction, FleetAction

    text = '[mission]\nend_action = "hold"\n[safety]\non_link_loss = "continue"\non_low_battery = "land_all"\n'
    c = load_config(write(tmp_path, text))
    assert c.mission.end_action is FleetAction.HOLD and c.safety.on_link_loss is FleetAction.CONTINUE
    assert c.safety.on_low_battery is BatteryAction.LAND_ALL and c.safety.on_geofence is FleetAction.HOLD
    assert json.dumps([c.mission.end_action, c.safety.on_low_battery]) == '["hold", "land_all"]'
    assert f"fleet: {c.safety.on_link_loss}" == "fleet: continue"


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "absent.toml")


def test_configs_sim_toml_spells_out_the_built_in_defaults():
    from pathlib import Path

    shipped = load_config(Path(__file__).parent.parent / "configs" / "sim.toml")
    built_in = default_config()
    for section in ("mission", "target", "swarm", "track", "yaw", "safety"):
        assert getattr(shipped, section) == getattr(built_in, section), section
    assert shipped.sim.gnss_sigma_h == built_in.sim.gnss_sigma_h


def test_every_section_is_declared_and_validated_by_the_one_field_helper():
    for cls in [*SECTIONS.values(), VehicleConfig]:  # [preflight] included: no validator of its own
        for f in fields(cls):
            assert set(f.metadata) == {"check", "choices"}, f"{cls.__name__}.{f.name} is not declared with fields.opt"
    empty = config_from_mapping(tomllib.loads("[preflight]\ncom_rc_in_mode = []\n"), "test")
    assert empty.preflight.com_rc_in_mode == ()  # an empty profile list: that parameter is not checked


@pytest.mark.parametrize(("second", "said"), [
    ('url = "udpin://0.0.0.0:14540"', "b: url 'udpin://0.0.0.0:14540' is a's url too; each vehicle needs its own"),
    ('url = "udpin://127.0.0.1:14541"\nuwb = "socket://127.0.0.1:7101"',
     "b: uwb 'socket://127.0.0.1:7101' is a's uwb too; each vehicle needs its own"),
])
def test_two_vehicles_sharing_a_link_or_a_sensor_port_are_refused(tmp_path, second, said):
    path = write(tmp_path, f"""
[[vehicles]]
id = "a"
url = "udpin://127.0.0.1:14540"
uwb = "socket://127.0.0.1:7101"
uwb_node = 1

[[vehicles]]
id = "b"
{second}
uwb_node = 2
""")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value) == f"{path}: [[vehicles]] {said}"
