//! Rover teams (thesis Section 6.3): a `[uav_team]` scenario with a `[rovers]` table.
//! The planners are a UAV team's, steered by Algorithm 6.1 (Algorithm 6.2); the true
//! vehicles are unicycles. The file is read by [`crate::uav_scenario`]; this module
//! makes it the kind table's `rover-team`.

use crate::kind_scenario::{BuildError, KindScenario, LoadedKind, Offsets};
use crate::run_file::RunSettings;
use crate::scenario::ScenarioError;
use crate::uav_scenario::{self, UavLoaded};
use mpc::team_kind::rover_team::{RoverTeam, TrueRovers};
use mpc::team_kind::uav::UavTeam;
use std::path::Path;

/// A loaded rover-team scenario: the UAV-team file it is and its rovers.
pub struct RoverLoaded {
    /// The `[uav_team]` scenario.
    pub team: UavLoaded,
    /// `[rovers]`: the true rovers and the planners' steering.
    pub rovers: RoverTeam,
}

impl LoadedKind for RoverLoaded {
    fn name(&self) -> &str {
        self.team.name()
    }
    fn run(&self) -> &RunSettings {
        self.team.run()
    }
    fn run_mut(&mut self) -> &mut RunSettings {
        self.team.run_mut()
    }
    fn size(&self) -> usize {
        self.team.size()
    }
    fn capacity(&self) -> mpc::Result<mpc::team_kind::Capacity> {
        self.team.capacity()
    }
    fn offsets_ms(&self) -> Option<Offsets> {
        self.team.offsets_ms()
    }
    fn staggered(&self) -> bool {
        self.team.staggered()
    }
    fn set_solver(&mut self, kind: mpc::solver::SolverKind) -> Result<(), String> {
        self.team.set_solver(kind)
    }
    fn for_realtime(&mut self) {
        self.team.for_realtime()
    }
}

impl KindScenario for RoverLoaded {
    const NAME: &'static str = "rover-team";
    type Kind = UavTeam;
    type World = TrueRovers;

    fn recognizes(text: &str) -> bool {
        uav_scenario::is_uav_team(text) && uav_scenario::has_rovers(text)
    }
    fn load(text: &str, path: &Path, vehicles: Option<usize>) -> Result<Self, ScenarioError> {
        let team = uav_scenario::parse(text, path, vehicles, None)?;
        let rovers = team.rovers.clone().ok_or_else(|| ScenarioError::Parse {
            file: path.to_path_buf(),
            reason: "a rover team needs a [rovers] table".into(),
        })?;
        Ok(Self { team, rovers })
    }
    fn planners(&self) -> Result<UavTeam, BuildError> {
        let t = &self.team;
        Ok(self
            .rovers
            .planners(t.design()?, t.goal_changes.clone(), t.first, t.settings))
    }
    fn plant(&self) -> Result<TrueRovers, BuildError> {
        let t = &self.team;
        Ok(self.rovers.plant(
            t.design()?,
            t.goal_changes.clone(),
            t.scenario.sim.disturbance,
        )?)
    }
}
