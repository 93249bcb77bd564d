//! The UR5 for the viewer: the URDF's serial chain turned into per-link poses from the
//! joint angles the arm reports (sim or hardware alike), and its visual shapes.

use anyhow::{Context, Result, bail};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// One visual shape of a link, in the link frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Visual {
    /// Pose of the shape in its link's frame.
    pub link_from_shape: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
}

/// The URDF shapes the viewer draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A cylinder along its local z, centred.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Length (m).
        length: f64,
    },
    /// A box, centred.
    Box {
        /// Edge lengths (m).
        size: [f64; 3],
    },
}

/// One link of the chain: its name, the joint that carries it, its visuals.
#[derive(Clone, Debug)]
pub struct Link {
    /// URDF link name.
    pub name: String,
    /// Pose of the joint origin in the parent link's frame.
    parent_from_joint: Isometry3<f64>,
    /// Revolute axis (joint frame) and index into the joint angles; `None` for fixed.
    revolute: Option<(Unit<Vector3<f64>>, usize)>,
    /// Shapes drawn for the link.
    pub visuals: Vec<Visual>,
}

/// The arm as a serial chain from the base link.
#[derive(Clone, Debug)]
pub struct Chain {
    /// Links base first; each one's parent is the one before.
    pub links: Vec<Link>,
}

fn pose(o: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = o.xyz.0;
    let [r, p, yw] = o.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yw),
    )
}

impl Chain {
    /// Read the chain from URDF text: it must be serial (each link the child of at most
    /// one joint, one child per link) with revolute and fixed joints only.
    pub fn from_urdf(text: &str) -> Result<Self> {
        let robot = urdf_rs::read_from_string(text).context("reading the UR5 URDF")?;
        let visuals = |name: &str| -> Vec<Visual> {
            robot
                .links
                .iter()
                .find(|l| l.name == name)
                .map(|l| {
                    l.visual
                        .iter()
                        .filter_map(|v| {
                            let shape = match &v.geometry {
                                urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
                                    radius: *radius,
                                    length: *length,
                                },
                                urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
                                _ => return None,
                            };
                            Some(Visual {
                                link_from_shape: pose(&v.origin),
                                shape,
                            })
                        })
                        .collect()
                })
                .unwrap_or_default()
        };
        let is_child = |l: &str| robot.joints.iter().any(|j| j.child.link == l);
        let Some(root) = robot.links.iter().find(|l| !is_child(&l.name)) else {
            bail!("the URDF has no root link");
        };
        let mut links = vec![Link {
            name: root.name.clone(),
            parent_from_joint: Isometry3::identity(),
            revolute: None,
            visuals: visuals(&root.name),
        }];
        let mut n_revolute = 0;
        loop {
            let parent = &links[links.len() - 1].name;
            let children: Vec<&urdf_rs::Joint> = robot
                .joints
                .iter()
                .filter(|j| &j.parent.link == parent)
                .collect();
            let j = match children.as_slice() {
                [] => break,
                [j] => *j,
                _ => bail!("link {parent} has several children: not a serial chain"),
            };
            let revolute = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let axis = Unit::try_new(Vector3::from(j.axis.xyz.0), 1e-9)
                        .with_context(|| format!("joint {} has a zero axis", j.name))?;
                    n_revolute += 1;
                    Some((axis, n_revolute - 1))
                }
                urdf_rs::JointType::Fixed => None,
                _ => bail!("joint {} is neither revolute nor fixed", j.name),
            };
            links.push(Link {
                name: j.child.link.clone(),
                parent_from_joint: pose(&j.origin),
                revolute,
                visuals: visuals(&j.child.link),
            });
            if links.len() > robot.links.len() {
                bail!("the URDF's joints form a loop");
            }
        }
        if n_revolute != 6 {
            bail!("the chain has {n_revolute} revolute joints, the UR5 has 6");
        }
        Ok(Self { links })
    }

    /// `base_from_link` for every link, from the six joint angles (rad).
    pub fn poses(&self, q: &[f64; 6]) -> Vec<Isometry3<f64>> {
        let mut out = Vec::with_capacity(self.links.len());
        let mut base_from_parent = Isometry3::identity();
        for l in &self.links {
            let turn = l.revolute.map_or(UnitQuaternion::identity(), |(axis, i)| {
                UnitQuaternion::from_axis_angle(&axis, q[i])
            });
            let base_from_link = base_from_parent
                * l.parent_from_joint
                * Isometry3::from_parts(Translation3::identity(), turn);
            out.push(base_from_link);
            base_from_parent = base_from_link;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use spinetwin_core::config::Patient;
    use spinetwin_sim::anatomy::Anatomy;
    use spinetwin_sim::rig::{base_from_patient_rest, start_pose};
    use spinetwin_sim::robot::{UR5_URDF, Ur5};

    #[test]
    fn the_chain_puts_the_tcp_where_the_simulated_arm_has_it() {
        let chain = Chain::from_urdf(UR5_URDF).unwrap();
        let names: Vec<&str> = chain.links.iter().map(|l| l.name.as_str()).collect();
        assert_eq!(names.first(), Some(&"base_link"));
        assert_eq!(names.last(), Some(&"tcp"));
        assert!(chain.links.iter().map(|l| l.visuals.len()).sum::<usize>() >= 9);
        // The start pose over a patient's sacrum, then the joints turned elsewhere.
        let anatomy = Anatomy::generate(&Patient::default());
        let start = start_pose(&anatomy, &base_from_patient_rest(&anatomy), 0.01);
        let mut arm = Ur5::new(&start, 500.0).unwrap();
        let mut q = arm.q();
        for _ in 0..2 {
            let poses = chain.poses(&q);
            let tcp = poses.last().unwrap();
            let sim = arm.tcp_pose();
            let d = (tcp.translation.vector - sim.translation.vector).norm();
            let a = tcp.rotation.angle_to(&sim.rotation);
            assert!(
                d < 1e-6 && a < 1e-6,
                "chain tcp off the sim's by {d} m, {a} rad at {q:?}"
            );
            q = [
                q[0] + 0.3,
                q[1] - 0.2,
                q[2] + 0.4,
                q[3] - 0.5,
                q[4] + 0.6,
                q[5] - 0.7,
            ];
            arm.set_joint_positions(&q);
        }
    }

    #[test]
    fn a_branching_or_short_chain_is_refused() {
        let two = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
            <joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
            <joint name="j2" type="fixed"><parent link="a"/><child link="c"/></joint></robot>"#;
        let e = Chain::from_urdf(two).unwrap_err().to_string();
        assert!(e.contains("several children"), "{e}");
        let one = r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
        let e = Chain::from_urdf(one).unwrap_err().to_string();
        assert!(e.contains("1 revolute"), "{e}");
    }
}
