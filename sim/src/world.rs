//! The simulated world: the cable and the two jaws, advanced one camera frame at a time
//! against the tool poses the robot reports. The world process runs it in real time; tests and
//! the evaluation run it in lock-step.

use crate::Point;
use crate::cable::{Body, BoxWalls, Cable, CableError, CableParams, Pin};
use crate::grasp::{Jaw, JawEvent, JawParams, ToolPose};
use crate::knots::{KnotError, KnotLayout, Tier, generate};

pub struct World {
    cable: Cable,
    jaws: [Jaw; 2],
    tools: [Option<ToolPose>; 2],
    pins: Vec<Pin>,
    bodies: Vec<Body>,
    seed: u64,
    frame: u64,
}

impl World {
    /// The world over `cable`, which sleeps while it rests with no tool near
    /// ([`Cable::allow_sleep`]): most of an episode's frames are the camera looking at a cable
    /// that lies still.
    pub fn new(mut cable: Cable, jaw: JawParams, seed: u64) -> Self {
        cable.allow_sleep(true);
        Self {
            cable,
            jaws: [Jaw::new(jaw.clone()), Jaw::new(jaw)],
            tools: [None; 2],
            pins: Vec::with_capacity(64),
            bodies: Vec::with_capacity(6),
            seed,
            frame: 0,
        }
    }

    /// The seeded knot of `tier` lying at the workspace centre, no tool holding it.
    pub fn with_knot(
        tier: Tier,
        seed: u64,
        params: &CableParams,
        jaw: JawParams,
    ) -> Result<(Self, KnotLayout), KnotError> {
        let knot = generate(tier, seed, params)?;
        Ok((Self::new(knot.cable, jaw, seed), knot.layout))
    }

    /// Advances one frame while each tool moves from where it was to `tools[side]` (`None`:
    /// that tool is not in the scene and holds nothing).
    pub fn step(&mut self, tools: [Option<ToolPose>; 2]) -> [JawEvent; 2] {
        self.pins.clear();
        self.bodies.clear();
        let mut events = [JawEvent::None; 2];
        for side in 0..2 {
            match tools[side] {
                Some(after) => {
                    let before = self.tools[side].unwrap_or(after);
                    events[side] =
                        self.jaws[side].update(&before, &after, &self.cable, &mut self.pins);
                    if self.jaws[side].params().collides {
                        self.add_tool_bodies(side, &before, &after);
                    }
                }
                None => self.jaws[side].release(),
            }
        }
        self.tools = tools;
        self.cable.step_frame_among(&self.pins, &self.bodies);
        self.frame += 1;
        events
    }

    /// Puts the cable in the box of the workcell (`None`: an open table).
    pub fn set_walls(&mut self, walls: Option<BoxWalls>) -> Result<(), CableError> {
        self.cable.set_walls(walls)
    }

    /// The tool of `side` as collision bodies moving from `before` to `after` this frame, with
    /// the jaw's friction (the cable drops non-finite ones).
    fn add_tool_bodies(&mut self, side: usize, before: &ToolPose, after: &ToolPose) {
        let jaw = &self.jaws[side];
        let friction = jaw.params().friction;
        let (from, to) = (jaw.collision_plates(before), jaw.collision_plates(after));
        for k in 0..from.len() {
            self.bodies.push(Body {
                from: from[k],
                to: to[k],
                friction,
            });
        }
    }

    pub fn cable(&self) -> &Cable {
        &self.cable
    }
    pub fn positions(&self) -> &[Point] {
        self.cable.positions()
    }
    pub fn jaw(&self, side: usize) -> &Jaw {
        &self.jaws[side.min(1)]
    }
    pub fn tools(&self) -> [Option<ToolPose>; 2] {
        self.tools
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn frame(&self) -> u64 {
        self.frame
    }
    pub fn time_s(&self) -> f64 {
        self.cable.time_s()
    }
    pub fn frame_s(&self) -> f64 {
        self.cable.params().frame_s()
    }
}
