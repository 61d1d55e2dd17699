//! Which objects an attempt could have moved: those the gripper or the arm's links touched, and
//! through contact those touching an object already reached (the table passes nothing on). The
//! disturbance of [`crate::episode`] is measured on these only: an object that moves without
//! being reached moves on its own, a simulation artefact (a drill wedged against a box rocked
//! through 20 s of settling and counted as disturbed by a lift 30 cm away, trial 34).

use rapier3d::prelude::RigidBodyHandle;

use crate::gripper::World;
use crate::scene::SimObject;

/// The reach of one attempt, updated after every physics step.
#[derive(Debug, Clone, PartialEq)]
pub struct Reach {
    robot: Vec<RigidBodyHandle>,
    /// Per object of the trial (same order): whether the attempt's contacts reached it.
    pub reached: Vec<bool>,
}

impl Reach {
    /// Nothing reached yet among `objects` objects, no robot bodies.
    pub fn new(objects: usize) -> Self {
        Self {
            robot: Vec::new(),
            reached: vec![false; objects],
        }
    }

    /// The bodies whose contacts reach objects (the gripper's and the links').
    pub fn set_robot(&mut self, bodies: impl IntoIterator<Item = RigidBodyHandle>) {
        self.robot = bodies.into_iter().collect();
    }

    /// Adds what the world's active contacts reach now, until nothing more is reached.
    pub fn update(&mut self, world: &World, objects: &[SimObject]) {
        loop {
            let passes_on: Vec<RigidBodyHandle> = objects
                .iter()
                .zip(&self.reached)
                .filter(|(_, &r)| r)
                .map(|(o, _)| o.body)
                .chain(self.robot.iter().copied())
                .collect();
            let mut grew = false;
            for (o, reached) in objects.iter().zip(self.reached.iter_mut()) {
                if !*reached
                    && world
                        .touching(o.body)
                        .into_iter()
                        .any(|c| world.body_of(c).is_some_and(|b| passes_on.contains(&b)))
                {
                    *reached = true;
                    grew = true;
                }
            }
            if !grew {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::test_objects;
    use crate::shapes::cube;
    use mmgrasp_geometry::Isometry3;
    use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary};
    use rapier3d::prelude::{ColliderBuilder, RigidBodyBuilder};

    #[test]
    fn contact_reaches_through_objects_and_not_through_the_table() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let mut world = World::new();
        let at = |x: f64| Isometry3::translation(x, 0.0, 0.0201);
        // Two 4 cm cubes side by side, a third apart; all on the table.
        let bodies =
            [0.5, 0.5399, 0.7].map(|x| world.add_object(&[cube(0.02)], &at(x), 500.0, 0.8));
        let objects = test_objects(&bodies, &lib);
        // A kinematic finger pressed 1 mm into the first cube's free side.
        let finger = world.physics.insert_body(
            RigidBodyBuilder::kinematic_position_based()
                .translation(rapier3d::prelude::Vector::new(0.471, 0.0, 0.02)),
        );
        world
            .physics
            .insert_collider(ColliderBuilder::cuboid(0.01, 0.01, 0.01), Some(finger));
        let mut reach = Reach::new(objects.len());
        reach.set_robot([finger]);
        for _ in 0..30 {
            world.step();
            reach.update(&world, &objects);
        }
        assert_eq!(reach.reached, [true, true, false]);
    }
}
