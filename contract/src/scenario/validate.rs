//! The rules of the scenario model: [`Scenario::validate`] checks every one, and the first
//! broken one is returned with the file, the field (a path such as `links[2].until`) and the
//! problem. Rules about the radio graph measure through [`crate::radio`].

use super::*;
use crate::radio::RadioGraph;

struct Check<'a> {
    file: &'a Path,
}

impl Check<'_> {
    fn fail(&self, field: impl Into<String>, problem: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid { file: self.file.to_path_buf(), field: field.into(), problem: problem.into() }
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be a positive number, got {v}")))
        }
    }

    fn finite(&self, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
        match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(self.fail(format!("{field}[{i}]"), "must be a finite number")),
            None => Ok(()),
        }
    }

    fn uav(&self, field: String, id: UavId, n: usize) -> Result<(), ScenarioError> {
        if !id.in_mission(n) {
            return Err(self.fail(field, format!("UAV {id} does not exist (the scenario has UAVs 1..={n})")));
        }
        Ok(())
    }

    fn kappa(&self, field: &str, kappa: &[Vec<f64>], cols: usize, theta_field: &str) -> Result<(), ScenarioError> {
        if kappa.is_empty() {
            return Ok(()); // absent: zero
        }
        if kappa.len() != 2 {
            return Err(self.fail(field, format!("must have 2 rows (x and y), got {}", kappa.len())));
        }
        for (r, row) in kappa.iter().enumerate() {
            if row.len() != cols {
                return Err(self.fail(
                    format!("{field}[{r}]"),
                    format!("has {} columns but `{theta_field}` lists {cols} base functions", row.len()),
                ));
            }
            self.finite(&format!("{field}[{r}]"), row)?;
        }
        Ok(())
    }
}

impl Scenario {
    /// Checks every rule of the model; the first broken one is returned.
    pub fn validate(&self, file: &Path) -> Result<(), ScenarioError> {
        let c = Check { file };
        if self.name.trim().is_empty() {
            return Err(c.fail("name", "must not be empty"));
        }
        c.positive("dt", self.dt)?;
        c.positive("duration", self.duration)?;
        if self.dt > self.duration {
            return Err(c.fail("dt", format!("{} is longer than the mission ({} s)", self.dt, self.duration)));
        }
        if let Some(cp) = self.control_period {
            c.positive("control_period", cp)?;
            let ratio = cp / self.dt;
            if (ratio - ratio.round()).abs() > 1e-6 || ratio.round() < 1.0 {
                return Err(c.fail(
                    "control_period",
                    format!("{cp} s is not a whole number of plant steps (dt = {} s)", self.dt),
                ));
            }
            if cp > self.duration {
                return Err(c.fail("control_period", format!("{cp} s is longer than the mission")));
            }
        }
        c.positive("formation.radius", self.formation.radius)?;
        c.finite("formation.omega", &[self.formation.omega])?;
        let g = &self.gains;
        if g.q.len() != 4 {
            return Err(c.fail("gains.q", format!("must list the 4 diagonal entries of Q, got {}", g.q.len())));
        }
        if g.r.len() != 2 {
            return Err(c.fail("gains.r", format!("must list the 2 diagonal entries of R, got {}", g.r.len())));
        }
        for (i, v) in g.q.iter().enumerate() {
            c.positive(&format!("gains.q[{i}]"), *v)?;
        }
        for (i, v) in g.r.iter().enumerate() {
            c.positive(&format!("gains.r[{i}]"), *v)?;
        }
        c.positive("gains.rho", g.rho)?;
        c.positive("gains.tau", g.tau)?;
        c.positive("gains.sigma", g.sigma)?;
        c.positive("gains.c0", g.c0)?;
        if !g.reform_pin && g.protocol != Protocol::Robust {
            return Err(c.fail("gains.reform_pin", "only the robust protocol has a re-formation pin to turn off"));
        }
        c.finite("target.x0", &self.target.x0)?;
        c.kappa("target.kappa", &self.target.kappa, self.target.theta.len(), "target.theta")?;
        if self.target.kappa.is_empty() && !self.target.theta.is_empty() {
            return Err(c.fail("target.kappa", "missing: `target.theta` lists base functions but no kappa0 is given"));
        }
        let n = self.uav.len();
        if n == 0 {
            return Err(c.fail("uav", "the scenario has no UAV (N = 0)"));
        }
        for (i, u) in self.uav.iter().enumerate() {
            if let Some(k) = self.uav[..i].iter().position(|o| o.id == u.id) {
                return Err(c.fail(format!("uav[{i}].id"), format!("UAV {} is listed twice (also uav[{k}])", u.id)));
            }
            if u.id.index() != i {
                return Err(c.fail(
                    format!("uav[{i}].id"),
                    format!("is {}, expected {} (ids run 1..=N in order)", u.id, i + 1),
                ));
            }
            c.finite(&format!("uav[{i}].p0"), &u.p0)?;
            c.finite(&format!("uav[{i}].v0"), &u.v0)?;
            c.kappa(&format!("uav[{i}].kappa"), &u.kappa, self.wind.theta.len(), "wind.theta")?;
        }
        self.validate_links(&c, n)?;
        for (i, b) in self.backup_sensor.iter().enumerate() {
            c.uav(format!("backup_sensor[{i}].uav"), b.uav, n)?;
            c.uav(format!("backup_sensor[{i}].covers"), b.covers, n)?;
            if b.uav == b.covers {
                return Err(c.fail(format!("backup_sensor[{i}]"), "a UAV cannot back itself up"));
            }
        }
        self.validate_faults(&c, n)?;
        self.validate_vehicle(&c)?;
        let hw = &self.hardware;
        for (field, v) in
            [("hardware.position_noise", hw.position_noise), ("hardware.velocity_noise", hw.velocity_noise)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(c.fail(field, format!("must be a number >= 0, got {v}")));
            }
        }
        if let Some(a) = hw.max_accel {
            c.positive("hardware.max_accel", a)?;
        }
        let ft = &self.fault_tolerance;
        c.positive("fault_tolerance.silence_timeout", ft.silence_timeout)?;
        let control_period = self.control_period();
        let silent_periods = (self.fault_tolerance.silence_timeout / control_period).ceil() as u64;
        if self.hardware.delay_ticks >= silent_periods.max(3) {
            return Err(c.fail(
                "hardware.delay_ticks",
                format!(
                    "{} periods of latency reach the silence timeout ({} s = {} periods): every neighbour would be declared lost",
                    self.hardware.delay_ticks, self.fault_tolerance.silence_timeout, silent_periods.max(3)
                ),
            ));
        }
        // Heartbeats are flooded one hop per radio delay: a UAV as far as the graph's diameter D
        // is last heard D * delay periods ago (D - 1 without latency, whose first hop carries
        // what the last step learnt). Older than the silence timeout, it is declared lost
        // while alive.
        let timeout_periods = silent_periods.max(3);
        let all: Vec<UavId> = UavId::all(n).collect();
        for (i, l) in self.links.iter().enumerate() {
            let Some(d) = RadioGraph::new(n, l, &[]).longest_path(&all) else { continue };
            let d = d as u64;
            let age = if self.hardware.delay_ticks == 0 { d.saturating_sub(1) } else { d * self.hardware.delay_ticks };
            if age > timeout_periods {
                return Err(c.fail(
                    "fault_tolerance.silence_timeout",
                    format!(
                        "{} s is {timeout_periods} control periods, but a heartbeat is {age} periods old when it has \
                         crossed the radio graph of links[{i}] (diameter {d}): UAVs that far would be declared lost \
                         while alive; use at least {} s",
                        ft.silence_timeout,
                        age as f64 * control_period
                    ),
                ));
            }
        }
        if !(0.0..=1.0).contains(&ft.omega_threshold) {
            return Err(
                c.fail("fault_tolerance.omega_threshold", format!("must lie in [0, 1], got {}", ft.omega_threshold))
            );
        }
        if let Some(a) = &self.avoidance {
            c.positive("avoidance.safety_radius", a.safety_radius)?;
            c.positive("avoidance.sensing_range", a.sensing_range)?;
            c.positive("avoidance.tcpa_threshold", a.tcpa_threshold)?;
            c.positive("avoidance.pn_gain", a.pn_gain)?;
            c.positive("avoidance.max_accel", a.max_accel)?;
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            c.positive(&format!("obstacles[{i}].radius"), o.radius)?;
            c.finite(&format!("obstacles[{i}].pos"), &o.pos)?;
            c.finite(&format!("obstacles[{i}].vel"), &o.vel)?;
            if !o.waypoints.is_empty() {
                c.positive(&format!("obstacles[{i}].speed"), o.speed)?;
            }
        }
        if !self.obstacles.is_empty() && self.avoidance.is_none() {
            return Err(c.fail("avoidance", "obstacles are given but no [avoidance] parameters"));
        }
        for (i, e) in self.expect.iter().enumerate() {
            let window = match e {
                Expectation::MaxErrorBelow { from, until, limit, .. }
                | Expectation::MaxErrorAbove { from, until, limit }
                | Expectation::FarSideErrorBelow { from, until, limit, .. } => Some((*from, *until, *limit)),
                Expectation::MinObstacleDistance { limit } | Expectation::MinUavDistance { limit, .. } => {
                    c.positive(&format!("expect[{i}].limit"), *limit)?;
                    None
                }
                Expectation::AssignmentAgreed { .. } => None,
            };
            if let Some((from, until, limit)) = window {
                c.positive(&format!("expect[{i}].limit"), limit)?;
                if !(from >= 0.0 && from < until && until <= self.duration + 1e-9) {
                    return Err(c.fail(
                        format!("expect[{i}]"),
                        format!("window [{from}, {until}) must be non-empty and inside [0, {}]", self.duration),
                    ));
                }
            }
            if let Expectation::FarSideErrorBelow { obstacle, .. } = e {
                if *obstacle >= self.obstacles.len() {
                    return Err(c.fail(format!("expect[{i}].obstacle"), format!("obstacle {obstacle} does not exist")));
                }
            }
        }
        c.positive("output.sample_period", self.output.sample_period)?;
        Ok(())
    }

    fn validate_links(&self, c: &Check<'_>, n: usize) -> Result<(), ScenarioError> {
        if self.links.is_empty() {
            return Err(c.fail("links", "at least one link interval is required"));
        }
        let mut expected_from = 0.0;
        let last = self.links.len() - 1;
        for (i, l) in self.links.iter().enumerate() {
            c.finite(&format!("links[{i}].from"), &[l.from])?;
            if (l.from - expected_from).abs() > 1e-9 {
                let what = if l.from > expected_from { "leaves a gap" } else { "overlaps the previous interval" };
                return Err(c.fail(
                    format!("links[{i}].from"),
                    format!("is {} but the previous interval ends at {expected_from}: the schedule {what}", l.from),
                ));
            }
            match l.until {
                Some(u) if u <= l.from => {
                    return Err(c.fail(format!("links[{i}].until"), format!("{u} is not after from = {}", l.from)));
                }
                Some(u) => expected_from = u,
                None if i != last => {
                    return Err(c.fail(format!("links[{i}].until"), "only the last interval may omit `until`"));
                }
                None => expected_from = f64::INFINITY,
            }
            for (k, e) in l.edges.iter().enumerate() {
                c.uav(format!("links[{i}].edges[{k}][0]"), e[0], n)?;
                c.uav(format!("links[{i}].edges[{k}][1]"), e[1], n)?;
                if e[0] == e[1] {
                    return Err(c.fail(format!("links[{i}].edges[{k}]"), format!("UAV {} linked to itself", e[0])));
                }
                if l.edges[..k].iter().any(|o| (o[0] == e[0] && o[1] == e[1]) || (o[0] == e[1] && o[1] == e[0])) {
                    return Err(
                        c.fail(format!("links[{i}].edges[{k}]"), format!("link {}-{} listed twice", e[0], e[1]))
                    );
                }
            }
            if l.pinned.is_empty() {
                return Err(c.fail(format!("links[{i}].pinned"), "no UAV sees the target in this interval"));
            }
            for (k, p) in l.pinned.iter().enumerate() {
                c.uav(format!("links[{i}].pinned[{k}]"), *p, n)?;
            }
            let cut_off = RadioGraph::new(n, l, &[]).unreachable(&l.pinned);
            if !cut_off.is_empty() && !l.partitioned {
                let ids: Vec<String> = cut_off.iter().map(|u| u.to_string()).collect();
                return Err(c.fail(
                    format!("links[{i}].edges"),
                    format!(
                        "UAV {} has no path to a UAV that sees the target (pinned {:?}); connect it, or set \
                         `partitioned = true` on this interval if the partition is meant",
                        ids.join(", "),
                        l.pinned.iter().map(|p| p.get()).collect::<Vec<_>>()
                    ),
                ));
            }
        }
        if expected_from < self.duration - 1e-9 {
            return Err(c.fail(
                format!("links[{last}].until"),
                format!("the schedule ends at {expected_from} before the mission ends at {}", self.duration),
            ));
        }
        Ok(())
    }

    fn validate_vehicle(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        let v = &self.vehicle;
        c.positive("vehicle.COM_OF_LOSS_T", v.com_of_loss_t)?;
        if !(v.com_fail_act_t.is_finite() && v.com_fail_act_t >= 0.0) {
            return Err(c.fail(
                "vehicle.COM_FAIL_ACT_T",
                format!("must be a number of seconds >= 0, got {}", v.com_fail_act_t),
            ));
        }
        if !(v.offboard_stream_s.is_finite() && v.offboard_stream_s >= 0.0) {
            return Err(c.fail(
                "vehicle.offboard_stream_s",
                format!("must be a number of seconds >= 0, got {}", v.offboard_stream_s),
            ));
        }
        c.positive("vehicle.telemetry_hz", v.telemetry_hz)?;
        c.positive("vehicle.heartbeat_hz", v.heartbeat_hz)?;
        c.positive("vehicle.altitude", v.altitude)?;
        Ok(())
    }

    fn validate_faults(&self, c: &Check<'_>, n: usize) -> Result<(), ScenarioError> {
        for (i, f) in self.faults.iter().enumerate() {
            let at = f.at();
            if !(at.is_finite() && at >= 0.0 && at < self.duration) {
                return Err(
                    c.fail(format!("faults[{i}].at"), format!("{at} is outside the mission [0, {})", self.duration))
                );
            }
            match f {
                Fault::Kill { uav, .. } | Fault::Rejoin { uav, .. } | Fault::VehicleLost { uav, .. } => {
                    c.uav(format!("faults[{i}].uav"), *uav, n)?
                }
                Fault::Freeze { uav, seconds, .. } => {
                    c.uav(format!("faults[{i}].uav"), *uav, n)?;
                    c.positive(&format!("faults[{i}].seconds"), *seconds)?;
                }
                Fault::Actuator { uav, omega, .. } => {
                    c.uav(format!("faults[{i}].uav"), *uav, n)?;
                    if !(0.0..=1.0).contains(omega) {
                        return Err(c.fail(format!("faults[{i}].omega"), format!("must lie in [0, 1], got {omega}")));
                    }
                }
                Fault::LinkCut { edge, until, .. } => {
                    c.uav(format!("faults[{i}].edge[0]"), edge[0], n)?;
                    c.uav(format!("faults[{i}].edge[1]"), edge[1], n)?;
                    if *until <= at {
                        return Err(c.fail(format!("faults[{i}].until"), "must be after `at`"));
                    }
                }
            }
        }
        if let Some(rk) = &self.random_kills {
            if !(rk.from >= 0.0 && rk.from < rk.until && rk.until <= self.duration) {
                return Err(c.fail("random_kills", "the window [from, until) must be non-empty and inside the mission"));
            }
            if rk.count > n {
                return Err(c.fail("random_kills.count", format!("{} kills but only {n} UAVs", rk.count)));
            }
            for (k, s) in rk.spare.iter().enumerate() {
                c.uav(format!("random_kills.spare[{k}]"), *s, n)?;
            }
        }
        Ok(())
    }
}
