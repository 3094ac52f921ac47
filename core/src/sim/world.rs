//! The MuJoCo plumbing every task shares: the model and data, the mocap-driven gripper, weld
//! grasps toggled at run time, 25 physics substeps per 20 Hz control step, and body poses.

use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};

use crate::data::{Event, EventKind, GeomDesc, GeomShape, SceneDesc, TaskKind};
use crate::{Error, Result};

/// Physics substeps per control step (0.002 s x 25 = 0.05 s, 20 Hz).
pub const SUBSTEPS: usize = 25;
/// The furthest the hand moves in one control step (0.6 m/s).
pub const MAX_STEP_M: f64 = 0.03;
/// Finger opening (per finger, from the centre) when open.
pub const FINGER_OPEN_M: f64 = 0.04;
/// Finger opening when closed on nothing.
pub const FINGER_EMPTY_M: f64 = 0.003;

/// An object the gripper can pick up.
#[derive(Clone, Debug)]
pub struct Graspable {
    pub name: &'static str,
    pub body: usize,
    /// The weld equality that holds it.
    pub weld: usize,
    /// Grasp point in the object's frame.
    pub grasp_local: [f64; 3],
    /// Half the width the fingers close to when holding it.
    pub half_width_m: f64,
    /// Grasp tolerance: |dx|, |dy| and |dz| between grip point and grasp point.
    pub tolerance_m: [f64; 3],
}

/// Model, data and gripper state of a running task.
pub struct World {
    data: MjData<Box<MjModel>>,
    hand_mocap: usize,
    hand_body: usize,
    fingers_qpos: [usize; 2],
    pub graspables: Vec<Graspable>,
    /// Index into `graspables` of the object held now.
    pub held: Option<usize>,
    /// Workspace bounds for the hand, (min, max) per axis.
    pub bounds: [[f64; 2]; 3],
    /// Height of the surface objects are released over (table top or bin floor); release events
    /// report the hand's height above it.
    pub support_height_m: f64,
}

/// The gripper the task scenes include (`<include file="gripper.xml"/>` in their worldbody).
const GRIPPER: &str = include_str!("../../../assets/gripper.xml");

/// Compiles a task scene as MuJoCo's own tools load it from `assets/`: the scene and the
/// gripper file it includes, here from memory (MuJoCo's virtual file system).
pub fn compile(task_xml: &str) -> Result<MjModel> {
    let bad = |e: &dyn std::fmt::Display| Error::Sim(format!("MJCF failed to compile: {e}"));
    let mut vfs = mujoco_rs::wrappers::MjVfs::new();
    vfs.add_from_buffer("scene.xml", task_xml.as_bytes()).map_err(|e| bad(&e))?;
    vfs.add_from_buffer("gripper.xml", GRIPPER.as_bytes()).map_err(|e| bad(&e))?;
    MjModel::from_xml_vfs("scene.xml", &vfs).map_err(|e| bad(&e))
}

impl World {
    /// Compiles the task scene `xml` (see [`compile`]) and looks up the gripper.
    pub fn new(xml: &str) -> Result<Self> {
        let model = compile(xml)?;
        let model = Box::new(model);
        let hand_body = body_id(&model, "hand")?;
        let hand_mocap = usize::try_from(model.body_mocapid()[hand_body])
            .map_err(|_| Error::Sim("body 'hand' is not a mocap body".into()))?;
        let qadr = |name: &str| -> Result<usize> {
            let j = model
                .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
                .ok_or_else(|| Error::Sim(format!("MJCF has no joint '{name}'")))?;
            Ok(model.jnt_qposadr()[j] as usize)
        };
        let fingers_qpos = [qadr("finger_left")?, qadr("finger_right")?];
        let data = MjData::new(model);
        Ok(Self {
            data,
            hand_mocap,
            hand_body,
            fingers_qpos,
            graspables: Vec::new(),
            held: None,
            bounds: [[-0.45, 0.45], [-0.55, 0.6], [0.8, 1.25]],
            support_height_m: 0.8,
        })
    }

    /// The compiled model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// Registers an object the gripper can hold through the weld named `weld`.
    pub fn add_graspable(&mut self, g: &GraspableSpec) -> Result<()> {
        let body = body_id(self.model(), g.body)?;
        let weld = self
            .model()
            .name_to_id(MjtObjBase::mjOBJ_EQUALITY, g.weld)
            .ok_or_else(|| Error::Sim(format!("MJCF has no equality '{}'", g.weld)))?;
        self.graspables.push(Graspable {
            name: g.name,
            body,
            weld,
            grasp_local: g.grasp_local,
            half_width_m: g.half_width_m,
            tolerance_m: g.tolerance_m,
        });
        Ok(())
    }

    /// Resets to the model's initial state with the hand at `hand_pos`, gripper open, nothing held.
    pub fn reset(&mut self, hand_pos: [f64; 3]) {
        self.data.reset();
        for i in 0..self.graspables.len() {
            let weld = self.graspables[i].weld;
            self.data.eq_active_mut()[weld] = false;
        }
        self.held = None;
        self.data.mocap_pos_mut()[self.hand_mocap] = hand_pos;
        self.data.mocap_quat_mut()[self.hand_mocap] = [1.0, 0.0, 0.0, 0.0];
        for &q in &self.fingers_qpos {
            self.data.qpos_mut()[q] = FINGER_OPEN_M;
        }
        self.data.ctrl_mut().fill(FINGER_OPEN_M);
        self.data.forward();
    }

    /// Places a free body at `pos` with yaw `yaw_rad` (joint named like the body) and zero velocity.
    pub fn place_free_body(&mut self, joint: &str, pos: [f64; 3], yaw_rad: f64) -> Result<()> {
        let j = self
            .model()
            .name_to_id(MjtObjBase::mjOBJ_JOINT, joint)
            .ok_or_else(|| Error::Sim(format!("MJCF has no joint '{joint}'")))?;
        let adr = self.model().jnt_qposadr()[j] as usize;
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        let q = &mut self.data.qpos_mut()[adr..adr + 7];
        q.copy_from_slice(&[pos[0], pos[1], pos[2], c, 0.0, 0.0, s]);
        self.data.forward();
        Ok(())
    }

    /// Runs physics for `n` substeps with the hand still (lets objects settle).
    pub fn settle(&mut self, n: usize) {
        for _ in 0..n {
            self.data.step();
        }
    }

    /// Applies an action `[x, y, z, grip]` (see the module docs of `sim`) for one control step.
    /// Missing or non-finite coordinates keep the hand where it is; a missing grip opens.
    pub fn apply_action(&mut self, action: &[f32], step_index: usize) -> Vec<Event> {
        let hand = self.hand_pos();
        let mut target = hand;
        for (i, t) in target.iter_mut().enumerate() {
            if let Some(v) = action.get(i).filter(|v| v.is_finite()) {
                *t = f64::from(*v);
            }
        }
        let close = action.get(3).is_some_and(|&g| g > 0.0);
        self.control_step(target, close, step_index)
    }

    /// Advances one control step: moves the hand toward `target` (clamped to the workspace and to
    /// [`MAX_STEP_M`]), grasps or releases on `close`, and steps physics [`SUBSTEPS`] times.
    /// Returns the grasp and release events of this step (with `step` = `step_index`).
    pub fn control_step(&mut self, target: [f64; 3], close: bool, step_index: usize) -> Vec<Event> {
        let mut events = Vec::new();
        let start = self.hand_pos();
        let mut goal = [0.0; 3];
        for i in 0..3 {
            goal[i] = target[i].clamp(self.bounds[i][0], self.bounds[i][1]);
        }
        let dist = (0..3).map(|i| (goal[i] - start[i]).powi(2)).sum::<f64>().sqrt();
        if dist > MAX_STEP_M {
            for i in 0..3 {
                goal[i] = start[i] + (goal[i] - start[i]) * MAX_STEP_M / dist;
            }
        }
        match (close, self.held) {
            (true, None) => {
                if let Some(i) = self.graspable_in_reach() {
                    self.attach(i);
                    events.push(Event {
                        step: step_index,
                        kind: EventKind::Grasped,
                        object: self.graspables[i].name.into(),
                        height_m: None,
                    });
                }
            }
            (false, Some(i)) => {
                let weld = self.graspables[i].weld;
                self.data.eq_active_mut()[weld] = false;
                self.held = None;
                let height = (start[2] - self.support_height_m) as f32;
                events.push(Event {
                    step: step_index,
                    kind: EventKind::Released,
                    object: self.graspables[i].name.into(),
                    height_m: Some(height),
                });
            }
            _ => {}
        }
        let finger = match (close, self.held) {
            (false, _) => FINGER_OPEN_M,
            (true, Some(i)) => self.graspables[i].half_width_m,
            (true, None) => FINGER_EMPTY_M,
        };
        self.data.ctrl_mut().fill(finger);
        for k in 1..=SUBSTEPS {
            let a = k as f64 / SUBSTEPS as f64;
            self.data.mocap_pos_mut()[self.hand_mocap] = [
                start[0] + a * (goal[0] - start[0]),
                start[1] + a * (goal[1] - start[1]),
                start[2] + a * (goal[2] - start[2]),
            ];
            self.data.step();
        }
        events
    }

    fn graspable_in_reach(&self) -> Option<usize> {
        let hand = self.hand_pos();
        self.graspables.iter().position(|g| {
            let p = self.world_point(g.body, g.grasp_local);
            (0..3).all(|i| (p[i] - hand[i]).abs() < g.tolerance_m[i])
        })
    }

    #[allow(unsafe_code)]
    fn attach(&mut self, i: usize) {
        let g = &self.graspables[i];
        let (weld, body) = (g.weld, g.body);
        // Pose of the object in the hand frame (the hand never rotates: identity orientation).
        let hand = self.hand_pos();
        let p = self.data.xpos()[body];
        let q = self.data.xquat()[body];
        let relpos = [p[0] - hand[0], p[1] - hand[1], p[2] - hand[2]];
        // SAFETY: `weld` is the id of a weld equality of this model, looked up by name, so the row
        // exists and holds mjNEQDATA numbers (anchor 0..3, relative pose 3..10, torque scale 10).
        // No other reference into the model is alive while the row is written, and the layout of
        // the model is not changed.
        let model = unsafe { self.data.model_mut() };
        let row = unsafe { &mut model.eq_data_mut()[weld] };
        row[0..3].copy_from_slice(&[0.0; 3]);
        row[3..6].copy_from_slice(&relpos);
        row[6..10].copy_from_slice(&q);
        row[10] = 1.0;
        self.data.eq_active_mut()[weld] = true;
        self.held = Some(i);
    }

    /// The grip point (hand origin) in world coordinates.
    pub fn hand_pos(&self) -> [f64; 3] {
        self.data.mocap_pos()[self.hand_mocap]
    }

    /// Opening of the two fingers (joint positions).
    pub fn finger_qpos(&self) -> [f64; 2] {
        [self.data.qpos()[self.fingers_qpos[0]], self.data.qpos()[self.fingers_qpos[1]]]
    }

    /// World position of body `body`.
    pub fn body_pos(&self, body: usize) -> [f64; 3] {
        self.data.xpos()[body]
    }

    /// World orientation of body `body`, (w, x, y, z).
    pub fn body_quat(&self, body: usize) -> [f64; 4] {
        self.data.xquat()[body]
    }

    /// A point given in `body`'s frame, in world coordinates.
    pub fn world_point(&self, body: usize, local: [f64; 3]) -> [f64; 3] {
        let p = self.data.xpos()[body];
        let m = self.data.xmat()[body];
        [
            p[0] + m[0] * local[0] + m[1] * local[1] + m[2] * local[2],
            p[1] + m[3] * local[0] + m[4] * local[1] + m[5] * local[2],
            p[2] + m[6] * local[0] + m[7] * local[1] + m[8] * local[2],
        ]
    }

    /// Body id by name.
    pub fn body(&self, name: &str) -> Result<usize> {
        body_id(self.model(), name)
    }

    /// Id of the hand body.
    pub fn hand_body(&self) -> usize {
        self.hand_body
    }

    /// Poses of all bodies as `nbody x 7` f32 (pos, quat wxyz), the hand's from its mocap target.
    pub fn body_poses(&self) -> Vec<f32> {
        let n = self.model().ffi().nbody as usize;
        let mut out = Vec::with_capacity(n * 7);
        for b in 0..n {
            let p = self.data.xpos()[b];
            let q = self.data.xquat()[b];
            out.extend([p[0], p[1], p[2], q[0], q[1], q[2], q[3]].map(|v| v as f32));
        }
        out
    }

    /// Number of bodies (world included).
    pub fn n_bodies(&self) -> usize {
        self.model().ffi().nbody as usize
    }

    /// The drawable scene: every geom with its body, shape, size, local pose and colour.
    pub fn scene(&self, task: TaskKind) -> SceneDesc {
        use mujoco_rs::prelude::MjtGeomBase as G;
        let m = self.model();
        let bodies = (0..self.n_bodies())
            .map(|b| m.id_to_name(MjtObjBase::mjOBJ_BODY, b).unwrap_or("world").to_owned())
            .collect();
        let mut geoms = Vec::new();
        for g in 0..m.ffi().ngeom as usize {
            let shape = match m.geom_type()[g] {
                G::mjGEOM_PLANE => GeomShape::Plane,
                G::mjGEOM_SPHERE => GeomShape::Sphere,
                G::mjGEOM_CAPSULE => GeomShape::Capsule,
                G::mjGEOM_CYLINDER => GeomShape::Cylinder,
                G::mjGEOM_BOX => GeomShape::Box,
                _ => continue,
            };
            geoms.push(GeomDesc {
                name: m.id_to_name(MjtObjBase::mjOBJ_GEOM, g).unwrap_or("").to_owned(),
                body: m.geom_bodyid()[g] as usize,
                shape,
                size: m.geom_size()[g].map(|v| v as f32),
                pos: m.geom_pos()[g].map(|v| v as f32),
                quat: m.geom_quat()[g].map(|v| v as f32),
                rgba: m.geom_rgba()[g],
            });
        }
        SceneDesc { task, bodies, geoms }
    }

    /// Raw access for the bare-`mj_step` benchmark.
    pub fn step_physics_once(&mut self) {
        self.data.step();
    }
}

/// How a task declares a graspable object.
#[derive(Clone, Copy, Debug)]
pub struct GraspableSpec {
    pub name: &'static str,
    pub body: &'static str,
    pub weld: &'static str,
    pub grasp_local: [f64; 3],
    pub half_width_m: f64,
    pub tolerance_m: [f64; 3],
}

fn body_id(model: &MjModel, name: &str) -> Result<usize> {
    model.name_to_id(MjtObjBase::mjOBJ_BODY, name).ok_or_else(|| Error::Sim(format!("MJCF has no body '{name}'")))
}
