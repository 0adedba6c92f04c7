//! Robot TOML validation: unknown keys and references the URDF lacks are errors naming the key.

use apprentice_robot::{ConfigError, ModelError, Robot, RobotError};

const URDF: &str = r#"<robot name="two">
  <link name="base"/>
  <link name="upper"><inertial><mass value="2"/><origin xyz="0 0 0.1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <joint name="j2" type="prismatic"><parent link="upper"/><child link="tool"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="0" upper="0.1" effort="10" velocity="0.5"/></joint>
</robot>"#;

fn config_error(toml: &str) -> ConfigError {
    match Robot::from_strs(toml, URDF) {
        Err(RobotError::Config { source, .. }) => source,
        other => panic!("expected a config error, got {other:?}"),
    }
}

fn key_of(e: &ConfigError) -> &str {
    match e {
        ConfigError::UnknownLink { key, .. }
        | ConfigError::UnknownJoint { key, .. }
        | ConfigError::Invalid { key, .. } => key,
        other => panic!("no key in {other:?}"),
    }
}

#[test]
fn a_valid_config_resolves() {
    let toml = r#"
name = "two"
camera_mount = "upper"
velocity_limits = { j1 = 1.5 }
[joint_groups]
arm = ["j1", "j2"]
[end_effectors.tool]
frame = "tool"
gripper_joints = ["j2"]
group = "arm"
[nominal]
j1 = 0.5
[poses.up]
j2 = 0.1
[support_contacts.pad]
frame = "tool"
polygon = [[0, 0], [0.1, 0], [0, 0.1]]
"#;
    let r = Robot::from_strs(toml, URDF).unwrap();
    assert_eq!(r.nominal, vec![0.5, 0.0]);
    assert_eq!(r.pose("up").unwrap().q, vec![0.5, 0.1]);
    assert_eq!(r.velocity_limits(), &[1.5, 0.5]);
    let ee = r.end_effector("tool").unwrap();
    assert_eq!(ee.gripper_dofs, vec![1]);
    assert_eq!(ee.approach_axis.as_slice(), &[0.0, 0.0, 1.0]);
    assert_eq!(ee.closing_axis.as_slice(), &[0.0, 1.0, 0.0]);
    assert_eq!(r.joint_group("arm").unwrap().dofs, vec![0, 1]);
    assert_eq!(r.camera_mount, r.model.frame_id("upper"));
    assert_eq!(r.support_contacts[0].polygon.len(), 3);
}

#[test]
fn unknown_keys_are_errors_naming_the_key() {
    for (toml, key) in [
        ("name = \"two\"\ncolour = \"red\"\n", "colour"),
        (
            "name = \"two\"\n[end_effectors.tool]\nframe = \"tool\"\napproach = [1, 0, 0]\n",
            "approach",
        ),
        (
            "name = \"two\"\n[support_contacts.pad]\nframe = \"tool\"\npolygon = []\nnormal = 1\n",
            "normal",
        ),
    ] {
        match config_error(toml) {
            ConfigError::Toml { message } => {
                assert!(
                    message.contains(&format!("unknown field `{key}`")),
                    "{message}"
                )
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn references_the_urdf_lacks_name_the_key() {
    let cases = [
        ("camera_mount = \"eye\"", "camera_mount"),
        (
            "[end_effectors.tool]\nframe = \"hand\"",
            "end_effectors.tool.frame",
        ),
        (
            "[end_effectors.tool]\nframe = \"tool\"\ngripper_joints = [\"finger\"]",
            "end_effectors.tool.gripper_joints",
        ),
        ("[joint_groups]\narm = [\"j1\", \"j3\"]", "joint_groups.arm"),
        ("[nominal]\nj9 = 0.0", "nominal.j9"),
        ("[poses.home]\nelbow = 0.0", "poses.home.elbow"),
        ("[velocity_limits]\nwrist = 1.0", "velocity_limits.wrist"),
        (
            "[support_contacts.foot]\nframe = \"sole\"\npolygon = [[0, 0], [1, 0], [0, 1]]",
            "support_contacts.foot.frame",
        ),
    ];
    for (body, key) in cases {
        let e = config_error(&format!("name = \"two\"\n{body}\n"));
        assert!(
            matches!(
                e,
                ConfigError::UnknownLink { .. } | ConfigError::UnknownJoint { .. }
            ),
            "{body}: {e:?}"
        );
        assert_eq!(key_of(&e), key, "{body}");
        assert!(e.to_string().contains(key));
    }
}

#[test]
fn invalid_values_name_the_key() {
    let cases = [
        ("[nominal]\nj1 = 2.0", "nominal.j1"),
        ("[poses.far]\nj2 = -0.5", "poses.far.j2"),
        ("[velocity_limits]\nj1 = 0.0", "velocity_limits.j1"),
        (
            "[end_effectors.t]\nframe = \"tool\"\napproach_axis = [0, 0, 0]",
            "end_effectors.t.approach_axis",
        ),
        (
            "[end_effectors.t]\nframe = \"tool\"\nclosing_axis = [0, 0.6, 0.8]",
            "end_effectors.t.closing_axis",
        ),
        (
            "[end_effectors.t]\nframe = \"tool\"\ngroup = \"legs\"",
            "end_effectors.t.group",
        ),
        ("[joint_groups]\narm = [\"j1\", \"j1\"]", "joint_groups.arm"),
        (
            "[support_contacts.f]\nframe = \"tool\"\npolygon = [[0, 0], [1, 0]]",
            "support_contacts.f.polygon",
        ),
        (
            // clockwise
            "[support_contacts.f]\nframe = \"tool\"\npolygon = [[0, 0], [0, 1], [1, 0]]",
            "support_contacts.f.polygon",
        ),
    ];
    for (body, key) in cases {
        let e = config_error(&format!("name = \"two\"\n{body}\n"));
        assert!(matches!(e, ConfigError::Invalid { .. }), "{body}: {e:?}");
        assert_eq!(key_of(&e), key, "{body}");
    }
}

#[test]
fn a_broken_urdf_is_a_model_error() {
    let bad = URDF.replace("<parent link=\"upper\"/>", "<parent link=\"elbow\"/>");
    match Robot::from_strs("name = \"two\"\n", &bad) {
        Err(RobotError::Model {
            source: ModelError::UnknownLink { joint, link },
            ..
        }) => {
            assert_eq!(joint, "j2");
            assert_eq!(link, "elbow");
        }
        other => panic!("{other:?}"),
    }
}
