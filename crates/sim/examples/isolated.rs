//! Each library object alone on the table, the oracle's best label grasps tried one by one in a
//! fresh world: isolates the gripper's physics from clutter.
//! `cargo run --release -p mmgrasp-sim --example isolated -- OBJECTS TRIES`

use mmgrasp_geometry::{Isometry3, UnitQuaternion, Vector3};
use mmgrasp_sim::episode::{Decision, Policy};
use mmgrasp_sim::execute::{attempt, Attempt, HOME};
use mmgrasp_sim::gripper::World;
use mmgrasp_sim::observe::observe;
use mmgrasp_sim::policy::Oracle;
use mmgrasp_sim::scene::{SimObject, OBJECT_FRICTION};
use mmgrasp_synth::instructions::{instructions_for, ObjectFacts, Phrasing};
use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary};

fn setup(lib: &ObjectLibrary, i: usize) -> (World, Vec<SimObject>) {
    let info = &lib.objects[i];
    let object = info.object().expect("object");
    let parts = mmgrasp_sim::shapes::physics_pieces(info.id, &object);
    let q = UnitQuaternion::from_euler_angles(0.3 * i as f64, 0.7 * i as f64, 1.1 * i as f64);
    let mut world = World::new();
    let body = world.add_object(
        &parts,
        &Isometry3::from_parts(Vector3::new(0.5, 0.0, 0.15).into(), q),
        info.category.density() as f32,
        OBJECT_FRICTION,
    );
    let objects = vec![SimObject {
        info: info.clone(),
        body,
    }];
    for k in 0..2400 {
        world.step();
        if k > 120 && mmgrasp_sim::scene::at_rest(&world, &objects) {
            break;
        }
    }
    (world, objects)
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let n = args.first().copied().unwrap_or(20);
    let tries = args.get(1).copied().unwrap_or(3);
    let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
    let mut oracle = Oracle::new(0);
    let (mut ok, mut total) = (0, 0);
    let only: Option<usize> = std::env::var("ONLY").ok().and_then(|v| v.parse().ok());
    if let Some(o) = only.filter(|_| std::env::var("PROBE").is_ok()) {
        probe(&lib, o);
        return;
    }
    for i in 0..n.min(lib.objects.len()) {
        if only.is_some_and(|o| o != i) {
            continue;
        }
        let (world, objects) = setup(&lib, i);
        let c = world.pose(objects[0].body).translation.vector;
        let facts = [ObjectFacts {
            id: objects[0].info.id,
            category: objects[0].info.category,
            colour: objects[0].info.colour.clone(),
            position: [c.x, c.y, c.z],
        }];
        let instruction = instructions_for(&facts, Phrasing::Seen, 0).remove(0);
        oracle.seed = i as u64;
        let obs = observe(&world, &objects, &lib, 0).expect("observe");
        let poses = vec![world.pose(objects[0].body)];
        let grasps = oracle.grasps(&Decision {
            observation: &obs,
            instruction: &instruction,
            objects: &objects,
            poses: &poses,
            world: &world,
            arm: HOME,
            actions_left: mmgrasp_sim::episode::MAX_ACTIONS,
        });
        let mut line = Vec::new();
        let mut done = 0;
        for g in &grasps {
            if done == tries {
                break;
            }
            let (mut w, objs) = setup(&lib, i);
            if std::env::var("MMGRASP_SIM_DEBUG").is_ok() {
                let palm = mmgrasp_sim::execute::palm_pose(g);
                let pose = w.pose(objs[0].body);
                let mesh = objs[0].info.object().unwrap().mesh();
                let half = mmgrasp_sim::execute::opening(g) / 2.0;
                let (mut between, mut xs) = (0, Vec::new());
                for v in &mesh.vertices {
                    let q = palm.inverse() * (pose * v);
                    if q.y.abs() < half && q.z.abs() < 0.01 {
                        xs.push(q.x);
                        if q.x > 0.0 && q.x < mmgrasp_sim::gripper::FINGER_LENGTH_M {
                            between += 1;
                        }
                    }
                }
                let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
                eprintln!("object at {:?}: {between} mesh vertices between the fingers, nearest x {lo:.3} (fingers 0..{})", pose.translation.vector.as_slice(), mmgrasp_sim::gripper::FINGER_LENGTH_M);
            }
            let mut arm = HOME;
            let a = attempt(&mut w, &objs, g, &mut arm).attempt;
            let s = match a {
                Attempt::Unreachable { .. } => continue,
                Attempt::Lifted { held: true, .. } => {
                    ok += 1;
                    "held".to_string()
                }
                Attempt::Lifted { held: false, .. } => "dropped".into(),
                Attempt::Missed => format!("missed(w{:.3},d{:.3})", g.width, g.depth),
                Attempt::Aborted { reason } => format!("aborted({reason})"),
            };
            done += 1;
            total += 1;
            line.push(s);
        }
        println!(
            "{i:3} {:?} {}: {}",
            objects[0].info.category,
            grasps.len(),
            line.join(" ")
        );
    }
    println!("held {ok}/{total}");
}

#[allow(dead_code)]
pub fn probe(lib: &ObjectLibrary, i: usize) {
    let (mut w, objs) = setup(lib, i);
    for k in 0..10 {
        println!(
            "t+{}s z {:.4}",
            k as f64 * 0.5,
            w.pose(objs[0].body).translation.vector.z
        );
        for _ in 0..120 {
            w.step();
        }
    }
}
