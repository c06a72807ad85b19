//! Pseudo-arclength continuation of one branch of period-N fixed points of
//! the cycle map in (x, Ω), MODEL.md §12, as a driver that asks one map
//! evaluation per round (`Branch::next`): every branch of every family asks
//! in the same round, so they integrate as lanes of one run.
//!
//! In scaled variables z = (e / L_e, ė / L_v, Ω / L_Ω) (a µm, ω_n·µm/s and
//! 100 rpm: the three of one order along a branch) the branch is the zero
//! set of F(z) = P_N(x; Ω) − x, two equations in three unknowns. A point
//! on it is predicted along the tangent (the null vector of the 2×3
//! Jacobian A = [J − I | ∂P_N/∂Ω], the cross product of its rows) and
//! corrected by Newton on F with the arclength condition t·(z − z_pred) =
//! 0, a 3×3 system; the step h grows on easy corrections and is halved on a
//! failed one, never below its minimum.
//!
//! At each accepted point the test functions of the events are read off
//! its Jacobian J = DP_N: det(J − I) (a real multiplier through +1: a
//! fold; the speed turns there), det(J + I) (through −1: a period
//! doubling), det J − 1 while the pair is complex (Neimark–Sacker), and the
//! orbit's contact signature (its region changes per period: a grazing). A
//! sign change between two points is located by secant steps (bisection
//! for the signature) on the arclength from the earlier point, each a
//! corrected point, until the bracket is below `loc_tol` in z.

use super::map::{Answer, Ask};

/// The three scales of z: (m, m/s, rpm) per unit.
pub type Scales = [f64; 3];

/// How a branch is followed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Control {
    /// arclength steps in z, smallest and largest
    pub h_min: f64,
    pub h_max: f64,
    /// converged where |F| (m, the rate over ω_n) is at most this
    pub tol: f64,
    /// an event is located when its bracket is below this in z
    pub loc_tol: f64,
    /// Newton iterations of one correction before the step is halved
    pub max_newton: u32,
    /// points of one branch at most
    pub max_points: usize,
    /// the speed range (rpm): the branch ends on its edges
    pub range: [f64; 2],
}

/// What an event is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    Fold,
    PeriodDoubling,
    NeimarkSacker,
    Grazing,
    End,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Fold => "fold",
            Kind::PeriodDoubling => "period-doubling",
            Kind::NeimarkSacker => "neimark-sacker",
            Kind::Grazing => "grazing",
            Kind::End => "end",
        }
    }

    /// The inverse of `name`.
    pub fn from_name(s: &str) -> Option<Kind> {
        [
            Kind::Fold,
            Kind::PeriodDoubling,
            Kind::NeimarkSacker,
            Kind::Grazing,
            Kind::End,
        ]
        .into_iter()
        .find(|k| k.name() == s)
    }
}

/// A point of a branch: the fixed point, its speed, its map's Jacobian
/// and multipliers, the orbit's N points and where it lies on the branch.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub x: [f64; 2],
    pub rpm: f64,
    pub residual: f64,
    pub jacobian: [[f64; 2]; 2],
    pub multipliers: [[f64; 2]; 2],
    /// P(x) … P_N(x)
    pub orbit: Vec<[f64; 2]>,
    /// the contact regions' changes per period (`map::Answer::changes`)
    pub changes: u32,
    /// the orbit's nearest approach to a flank it does not touch, or its
    /// shallowest touch (m, signed: below 0 in contact)
    pub graze_gap: f64,
    /// the orbit's metrics (`shape`: over four periods)
    pub metrics: crate::observe::moments::Metrics<f64>,
    /// arclength from the branch's start (z units)
    pub s: f64,
    /// the unit tangent there (z units), oriented along the branch
    pub t: [f64; 3],
}

impl Point {
    pub fn stable(&self) -> bool {
        modulus(self.multipliers[0]) < 1.0
    }
}

/// A located event.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub kind: Kind,
    pub at: Point,
    pub stable_before: bool,
    pub stable_after: bool,
    pub detail: String,
    /// the flip eigenvector at a period doubling (x units), for switching
    pub flip: Option<[f64; 2]>,
}

fn modulus(z: [f64; 2]) -> f64 {
    z[0].hypot(z[1])
}

/// The test functions of a point: det(J − I), det(J + I), det J − 1
/// (where the multipliers are a complex pair, else NaN: no test).
pub fn tests(j: [[f64; 2]; 2], mu: [[f64; 2]; 2]) -> [f64; 3] {
    let tr = j[0][0] + j[1][1];
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let ns = if mu[0][1] != 0.0 { det - 1.0 } else { f64::NAN };
    [det - tr + 1.0, det + tr + 1.0, ns]
}

/// z of a physical state.
fn scaled(x: [f64; 2], rpm: f64, sc: &Scales) -> [f64; 3] {
    [x[0] / sc[0], x[1] / sc[1], rpm / sc[2]]
}

fn physical(z: [f64; 3], sc: &Scales) -> ([f64; 2], f64) {
    ([z[0] * sc[0], z[1] * sc[1]], z[2] * sc[2])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn axpy(a: [f64; 3], h: f64, t: [f64; 3]) -> [f64; 3] {
    [a[0] + h * t[0], a[1] + h * t[1], a[2] + h * t[2]]
}

/// A = [J − I | ∂P/∂Ω] in z units (2×3) and F in z units.
fn scaled_system(a: &Answer, sc: &Scales) -> ([[f64; 3]; 2], [f64; 2]) {
    let j = a.jacobian;
    let ((le, lv), lw) = ((sc[0], sc[1]), sc[2]);
    (
        [
            [j[0][0] - 1.0, j[0][1] * lv / le, a.dw[0] * lw / le],
            [j[1][0] * le / lv, j[1][1] - 1.0, a.dw[1] * lw / lv],
        ],
        [a.f[0] / le, a.f[1] / lv],
    )
}

/// The null vector of a 2×3 matrix: its rows' cross product, normed.
fn null_vector(m: &[[f64; 3]; 2]) -> Option<[f64; 3]> {
    let (r, q) = (m[0], m[1]);
    let c = [
        r[1] * q[2] - r[2] * q[1],
        r[2] * q[0] - r[0] * q[2],
        r[0] * q[1] - r[1] * q[0],
    ];
    let n = norm(c);
    (n > 0.0 && n.is_finite()).then(|| [c[0] / n, c[1] / n, c[2] / n])
}

/// Solves the 3×3 system [A; t] Δ = −[F; c].
fn newton_step(a: &[[f64; 3]; 2], t: [f64; 3], f: [f64; 2], c: f64) -> Option<[f64; 3]> {
    let m = nalgebra::Matrix3::new(
        a[0][0], a[0][1], a[0][2], a[1][0], a[1][1], a[1][2], t[0], t[1], t[2],
    );
    let rhs = nalgebra::Vector3::new(-f[0], -f[1], -c);
    let d = m.lu().solve(&rhs)?;
    let d = [d[0], d[1], d[2]];
    d.iter().all(|x| x.is_finite()).then_some(d)
}

/// The flip eigenvector of J (J v = −v), x units, unit length in z.
pub fn flip_vector(j: [[f64; 2]; 2], sc: &Scales) -> [f64; 2] {
    // (J + I) v = 0: from the row of (J + I) with the larger entries
    let (a, b, c, d) = (j[0][0] + 1.0, j[0][1], j[1][0], j[1][1] + 1.0);
    let v = if a.abs() + b.abs() >= c.abs() + d.abs() {
        [-b, a]
    } else {
        [-d, c]
    };
    let zs = [v[0] / sc[0], v[1] / sc[1]];
    let n = zs[0].hypot(zs[1]);
    if n > 0.0 {
        [v[0] / n, v[1] / n]
    } else {
        [sc[0], 0.0]
    }
}

/// Where a correction is going.
#[derive(Clone, Debug)]
enum Goal {
    /// the branch's first point: Newton at the start's fixed speed
    Start,
    /// the next point, predicted from `from` along its tangent by h
    Step,
    /// a point on the event bracket: (arclength from the last point, test
    /// value) at its ends, the step's point beyond it, the side kept last
    /// (Illinois: a side kept twice has its value halved)
    Locate {
        kind: Kind,
        lo: (f64, f64),
        hi: (f64, f64),
        far: Box<Point>,
        side: i8,
    },
    /// the branch's end at the range's edge (speed fixed there)
    Edge { rpm: f64 },
    /// past a corner (`CORNER_TRIES`): a step from the last point along
    /// its tangent, or with the tangent's speed reversed
    Corner { reflect: bool },
}

/// The restarts tried where the corrector fails at the minimum step: (the
/// tangent's speed reversed, the step in minimum steps). A branch through
/// a grazing has a corner there (the map is only piecewise smooth: MODEL.md
/// §12), and at a fold at grazing the speed turns at it: no step along the
/// incoming tangent converges however small, one past the corner does.
/// The last two reach across a corner whose far side starts a stretch away
/// (at a doubling at grazing the far branch can be far from the near one's
/// end); what they land on may be a branch already followed, which the
/// run checks (`mod::joined`).
const CORNER_TRIES: [(bool, f64); 7] = [
    (false, 8.0),
    (true, 8.0),
    (false, 64.0),
    (true, 64.0),
    (true, 512.0),
    (false, 2048.0),
    (false, 8192.0),
];

/// How often a Newton update past a corner is halved before the restart
/// is given up (`Branch::next`), in the second round of `CORNER_TRIES`
/// (`CORNER_RESTARTS`). MWF 0.7075 Pa s, the upper branch's doubling at
/// grazing at 4920.09 rpm: undamped, every restart's corrector went
/// 1.7e-7 → 3.8e-9 → 1.7e-7 m (to the far side and back to the near one)
/// and the branch ended there; with each update that raises |F| halved
/// until it lowers it (up to six times) a restart converges on the far
/// side. The first round is undamped, so that a corner it passes is passed
/// as before: damped from the first try, the lower branch at 2.156 Pa s
/// ended at a corner at 2510 rpm it had passed.
const DAMPINGS: u32 = 6;

/// The restarts past a corner in all: `CORNER_TRIES` undamped, then again
/// damped.
const CORNER_RESTARTS: usize = 2 * CORNER_TRIES.len();

/// A branch being followed.
#[derive(Clone, Debug)]
pub struct Branch {
    pub family: usize,
    pub period: u32,
    pub points: Vec<Point>,
    pub events: Vec<Event>,
    pub done: bool,
    /// why it ended (an `end` event's detail)
    pub end: Option<String>,
    sc: Scales,
    ctl: Control,
    h: f64,
    goal: Goal,
    /// the correction's iterate, its predictor and the tangent it keeps
    z: [f64; 3],
    z_pred: [f64; 3],
    t_pred: [f64; 3],
    iter: u32,
    last_residual: f64,
    /// past a corner: the iterate the last Newton update left, that update,
    /// and how often it has been halved (`DAMPINGS`)
    z_from: [f64; 3],
    update: [f64; 3],
    damped: u32,
    /// the tangent the first step must follow (a start inside the range:
    /// toward its inside; a switched branch: along the flip vector)
    t0: Option<[f64; 3]>,
    /// switched at a doubling: its first point is the bifurcation (a
    /// multiplier of P_2N at +1), not a change along it
    switched: bool,
    /// restarts past a corner tried from the last point
    corner: usize,
    /// whether the branch has been restarted past a corner (its end then
    /// says so)
    pub restarted: bool,
}

impl Branch {
    /// A branch from the guess x at rpm (refined there first), its first
    /// step along `t0` when given (z units), else into the speed range.
    pub fn new(
        family: usize,
        period: u32,
        x: [f64; 2],
        rpm: f64,
        sc: Scales,
        ctl: Control,
        t0: Option<[f64; 3]>,
    ) -> Self {
        let z = scaled(x, rpm, &sc);
        Branch {
            family,
            period,
            points: vec![],
            events: vec![],
            done: false,
            end: None,
            sc,
            ctl,
            h: (ctl.h_max * 0.25).max(ctl.h_min),
            goal: Goal::Start,
            z,
            z_pred: z,
            t_pred: [0.0, 0.0, 1.0],
            iter: 0,
            last_residual: f64::INFINITY,
            z_from: [0.0; 3],
            update: [0.0; 3],
            damped: 0,
            t0,
            switched: false,
            corner: 0,
            restarted: false,
        }
    }

    /// A branch switched at a period doubling: period 2N from the located
    /// point along the flip vector, the point itself its first (a fixed
    /// point of P_2N too).
    pub fn switched(
        family: usize,
        at: &Point,
        period: u32,
        flip: [f64; 2],
        sc: Scales,
        ctl: Control,
    ) -> Self {
        let t = [flip[0] / sc[0], flip[1] / sc[1], 0.0];
        let n = norm(t);
        let t = [t[0] / n, t[1] / n, 0.0];
        let mut b = Branch::new(family, period, at.x, at.rpm, sc, ctl, Some(t));
        b.h = (ctl.h_max * 0.05).max(ctl.h_min * 4.0);
        b.switched = true;
        b
    }

    /// What the branch asks of the map next (None: it is done).
    pub fn ask(&self) -> Option<Ask> {
        if self.done {
            return None;
        }
        let (x, rpm) = physical(self.z, &self.sc);
        Some(Ask {
            family: self.family,
            period: self.period,
            x,
            rpm,
        })
    }

    pub fn finish(&mut self, why: String) {
        if let Some(p) = self.points.last().cloned() {
            self.events.push(Event {
                kind: Kind::End,
                stable_before: p.stable(),
                stable_after: p.stable(),
                at: p,
                detail: why.clone(),
                flip: None,
            });
        }
        self.end = Some(why);
        self.done = true;
    }

    /// A point from a converged answer at z, its tangent oriented like
    /// `along`.
    fn point(&self, a: &Answer, along: [f64; 3], s: f64) -> Option<Point> {
        let (m, _) = scaled_system(a, &self.sc);
        let mut t = null_vector(&m)?;
        if dot(t, along) < 0.0 {
            t = [-t[0], -t[1], -t[2]];
        }
        let (x, rpm) = physical(self.z, &self.sc);
        Some(Point {
            x,
            rpm,
            residual: a.residual,
            jacobian: a.jacobian,
            multipliers: a.multipliers,
            orbit: a.orbit.clone(),
            changes: a.changes,
            graze_gap: a.graze_gap,
            metrics: a.metrics,
            s,
            t,
        })
    }

    fn predict(&mut self, from: &Point, h: f64) {
        self.z_pred = axpy(scaled(from.x, from.rpm, &self.sc), h, from.t);
        self.t_pred = from.t;
        self.z = self.z_pred;
        self.iter = 0;
        self.last_residual = f64::INFINITY;
        self.damped = 0;
    }

    /// The step failed: halved and predicted again; below the minimum
    /// step a restart past a corner; the branch ends when none converges.
    fn retry(&mut self) {
        self.h *= 0.5;
        if self.h < self.ctl.h_min {
            if self.corner >= CORNER_RESTARTS {
                self.finish(format!(
                    "the corrector failed at the minimum step ({:e} in z), and past a corner ({} restarts, {} of them damped)",
                    self.ctl.h_min,
                    CORNER_RESTARTS,
                    CORNER_TRIES.len()
                ));
                return;
            }
            let (reflect, mult) = CORNER_TRIES[self.corner % CORNER_TRIES.len()];
            self.corner += 1;
            let from = self.points.last().expect("a point").clone();
            let mut t = from.t;
            if reflect {
                t[2] = -t[2];
            }
            let n = norm(t);
            let t = [t[0] / n, t[1] / n, t[2] / n];
            self.predict(&Point { t, ..from }, mult * self.ctl.h_min);
            self.goal = Goal::Corner { reflect };
            return;
        }
        let from = self.points.last().expect("a point").clone();
        self.goal = Goal::Step;
        let h = self.h;
        self.predict(&from, h);
    }

    /// Takes the map's answer to the last ask and sets up the next.
    pub fn next(&mut self, answer: Option<Answer>) {
        if self.done {
            return;
        }
        let Some(a) = answer else {
            match self.goal {
                Goal::Start => self.finish("the start's window diverged".into()),
                Goal::Locate { .. } | Goal::Edge { .. } => self.give_up_locating(),
                Goal::Step | Goal::Corner { .. } => self.retry(),
            }
            return;
        };
        let converged = a.residual <= self.ctl.tol;
        let (m, f) = scaled_system(&a, &self.sc);
        match self.goal.clone() {
            Goal::Start => {
                if converged {
                    let along = self.t0.unwrap_or([0.0, 0.0, self.inward()]);
                    let Some(p) = self.point(&a, along, 0.0) else {
                        return self.finish("no tangent at the start".into());
                    };
                    let p = match self.t0 {
                        Some(t0) => Point { t: t0, ..p },
                        None => p,
                    };
                    self.points.push(p.clone());
                    self.goal = Goal::Step;
                    let h = self.h;
                    self.predict(&p, h);
                    return;
                }
                // Newton at the fixed speed: the last row fixes Ω
                if self.iter >= 2 * self.ctl.max_newton {
                    return self.finish(format!(
                        "the start did not converge (|F| {:.1e} m)",
                        a.residual
                    ));
                }
                match newton_step(&m, [0.0, 0.0, 1.0], f, 0.0) {
                    Some(d) => {
                        self.z = [self.z[0] + d[0], self.z[1] + d[1], self.z[2]];
                        self.iter += 1;
                    }
                    None => self.finish("a singular Jacobian at the start".into()),
                }
            }
            Goal::Edge { rpm } => {
                if converged {
                    let prev = self.points.last().expect("a point").clone();
                    let zl = scaled(prev.x, prev.rpm, &self.sc);
                    let s = prev.s + norm(sub(self.z, zl));
                    if let Some(p) = self.point(&a, prev.t, s) {
                        self.accept_point(p);
                    }
                    return self.finish(format!("the range's edge, {rpm} rpm"));
                }
                self.iter += 1;
                if self.iter > self.ctl.max_newton {
                    return self.finish(format!("the range's edge, {rpm} rpm (not reached)"));
                }
                match newton_step(&m, [0.0, 0.0, 1.0], f, 0.0) {
                    Some(d) => self.z = [self.z[0] + d[0], self.z[1] + d[1], self.z[2]],
                    None => self.finish(format!("the range's edge, {rpm} rpm (not reached)")),
                }
            }
            Goal::Step | Goal::Locate { .. } | Goal::Corner { .. } => {
                if converged {
                    return match self.goal {
                        Goal::Corner { reflect } => self.past_corner(a, reflect),
                        _ => self.converged(a),
                    };
                }
                // past a corner the map is two smooth pieces, and a full
                // Newton update from one can land on the other and come
                // back (a two-cycle about the far side's fixed point, which
                // lies by the kink): in the second round of restarts an
                // update that raises |F| is halved until it lowers it
                if matches!(self.goal, Goal::Corner { .. })
                    && self.corner > CORNER_TRIES.len()
                    && self.iter > 0
                    && !(a.residual < self.last_residual)
                    && self.damped < DAMPINGS
                {
                    self.damped += 1;
                    let k = 0.5f64.powi(self.damped as i32);
                    self.z = axpy(self.z_from, k, self.update);
                    return;
                }
                self.damped = 0;
                self.iter += 1;
                if self.iter > self.ctl.max_newton || !(a.residual < 4.0 * self.last_residual) {
                    return match self.goal {
                        Goal::Locate { .. } => self.give_up_locating(),
                        _ => self.retry(),
                    };
                }
                self.last_residual = a.residual;
                let c = dot(self.t_pred, sub(self.z, self.z_pred));
                match newton_step(&m, self.t_pred, f, c) {
                    Some(d) => {
                        self.z_from = self.z;
                        self.update = d;
                        self.z = axpy(self.z, 1.0, d);
                    }
                    None => match self.goal {
                        Goal::Locate { .. } => self.give_up_locating(),
                        _ => self.retry(),
                    },
                }
            }
        }
    }

    /// +1 or −1: the tangent's speed sign that points into the range.
    fn inward(&self) -> f64 {
        let rpm = self.z[2] * self.sc[2];
        let [lo, hi] = self.ctl.range;
        if (rpm - lo).abs() <= (hi - rpm).abs() {
            1.0
        } else {
            -1.0
        }
    }

    fn give_up_locating(&mut self) {
        // the bracket's far end stands as the next point, the event
        // reported where its bracket was left
        match self.goal.clone() {
            Goal::Locate { kind, far, .. } => {
                // the event at the bracket's end nearer it: where the
                // orbit comes nearer the flank (a grazing) or the test
                // nearer 0
                let before = self.points.last().expect("a point").clone();
                let how_near = |p: &Point| match kind {
                    Kind::Grazing => p.graze_gap.abs(),
                    _ => self.test_of(kind, p).abs(),
                };
                let at = if how_near(&before) <= how_near(&far) {
                    &before
                } else {
                    &far
                };
                let note = format!(
                    "(located to its bracket only, {:.3e} rpm wide: the corrector failed inside it)",
                    (far.rpm - before.rpm).abs()
                );
                self.record(kind, &before, at, &far, &note);
                self.accept_point(*far);
            }
            Goal::Edge { rpm } => {
                return self.finish(format!("the range's edge, {rpm} rpm (not reached)"));
            }
            _ => {}
        }
        self.goal = Goal::Step;
        self.take_step();
    }

    fn converged(&mut self, a: Answer) {
        let prev = self.points.last().expect("a point").clone();
        let zl = scaled(prev.x, prev.rpm, &self.sc);
        match self.goal.clone() {
            Goal::Step => {
                let s = prev.s + norm(sub(self.z, zl));
                let Some(p) = self.point(&a, prev.t, s) else {
                    return self.retry();
                };
                let easy = self.iter <= 2;
                if let Some(kind) = self.crossed(&prev, &p) {
                    // locate it: a secant point of the bracket [prev, p]
                    self.goal = Goal::Locate {
                        kind,
                        lo: (0.0, self.test_of(kind, &prev)),
                        hi: (p.s - prev.s, self.test_of(kind, &p)),
                        far: Box::new(p),
                        side: 0,
                    };
                    return self.locate_next();
                }
                self.accept_point(p);
                if easy {
                    self.h = (self.h * 1.5).min(self.ctl.h_max);
                }
                self.take_step();
            }
            Goal::Locate {
                kind,
                lo,
                hi,
                far,
                side,
            } => {
                let s_rel = dot(prev.t, sub(self.z, zl));
                let Some(m) = self.point(&a, prev.t, prev.s + s_rel) else {
                    return self.give_up_locating();
                };
                let v = self.test_of(kind, &m);
                let near = (v > 0.0) == (lo.1 > 0.0);
                if near && let Some(k2) = self.crossed(&prev, &m) {
                    // another event lies between the last point and m,
                    // before this one: located first, from m the step
                    // goes on and meets this one again
                    self.goal = Goal::Locate {
                        kind: k2,
                        lo: (0.0, self.test_of(k2, &prev)),
                        hi: (s_rel, self.test_of(k2, &m)),
                        far: Box::new(m),
                        side: 0,
                    };
                    return self.locate_next();
                }
                let (lo, hi, side) = if near {
                    // the event lies beyond m: m is the branch's, the
                    // bracket now from it
                    let hv = if side == -1 { hi.1 * 0.5 } else { hi.1 };
                    ((0.0, v), (hi.0 - s_rel, hv), -1)
                } else {
                    let lv = if side == 1 { lo.1 * 0.5 } else { lo.1 };
                    ((lo.0, lv), (s_rel, v), 1)
                };
                if near {
                    self.accept_point(m.clone());
                }
                if hi.0 - lo.0 <= self.ctl.loc_tol || !v.is_finite() {
                    // located to the bracket: the event at m
                    let before = if near { m.clone() } else { prev.clone() };
                    self.record(kind, &before, &m, &far, "");
                    if !near {
                        self.accept_point(m);
                    }
                    let last_s = self.points.last().expect("a point").s;
                    if far.s > last_s {
                        self.accept_point(*far);
                    }
                    self.goal = Goal::Step;
                    return self.take_step();
                }
                self.goal = Goal::Locate {
                    kind,
                    lo,
                    hi,
                    far,
                    side,
                };
                self.locate_next();
            }
            _ => {}
        }
    }

    /// A restart past a corner converged: kept where it is not back on
    /// the incoming branch (its state moved along the incoming tangent's,
    /// and its speed along it, or against it where the tangent's speed was
    /// reversed), the corner a grazing event at the last point.
    fn past_corner(&mut self, a: Answer, reflect: bool) {
        let prev = self.points.last().expect("a point").clone();
        let d = sub(self.z, scaled(prev.x, prev.rpm, &self.sc));
        let ahead = d[0] * prev.t[0] + d[1] * prev.t[1] > 0.0;
        let turned = d[2] * prev.t[2] < 0.0;
        // the far side of a grazing has another sequence of contact
        // regions; a restart with the last point's is the incoming branch
        // found again (near a corner the last tangent is no guide to that)
        if !ahead || turned != reflect || a.changes == prev.changes {
            return self.retry();
        }
        let Some(p) = self.point(&a, self.t_pred, prev.s + norm(d)) else {
            return self.retry();
        };
        // a period-2N branch landing on a period-N orbit is that orbit
        // again, not this branch's far side
        if self.period.is_multiple_of(2) && on_half_period(&p, self.period, &self.sc) {
            return self.retry();
        }
        let how = if reflect {
            "a corner where the speed turns: the branch restarted on its far side"
        } else {
            "a corner: the branch restarted on its far side"
        };
        match self.events.last_mut() {
            // the grazing located at the corner, now with its far side
            Some(e) if e.kind == Kind::Grazing && (e.at.s - prev.s).abs() <= 1e-9 => {
                if reflect && !e.detail.contains("fold at grazing") {
                    e.detail += "; fold at grazing";
                }
                e.detail = format!("{} ({how})", e.detail);
                e.stable_after = p.stable();
            }
            _ => {
                let note = format!("({how})");
                self.record(Kind::Grazing, &prev, &prev, &p, &note);
            }
        }
        self.h = CORNER_TRIES[(self.corner - 1) % CORNER_TRIES.len()].1 * self.ctl.h_min;
        self.restarted = true;
        self.accept_point(p);
        self.goal = Goal::Step;
        self.take_step();
    }

    /// The next trial of a location: the secant (Illinois) point of the
    /// bracket, bisection for the discrete signature.
    fn locate_next(&mut self) {
        let Goal::Locate { kind, lo, hi, .. } = self.goal else {
            return;
        };
        let s = if kind == Kind::Grazing || !(lo.1.is_finite() && hi.1.is_finite()) {
            0.5 * (lo.0 + hi.0)
        } else {
            let t = lo.1 / (lo.1 - hi.1);
            let t = t.clamp(0.05, 0.95);
            lo.0 + t * (hi.0 - lo.0)
        };
        let from = self.points.last().expect("a point").clone();
        self.predict(&from, s);
    }

    fn take_step(&mut self) {
        let [lo, hi] = self.ctl.range;
        let n = self.points.len();
        let last = self.points[n - 1].clone();
        if n >= 2 && (last.rpm < lo || last.rpm > hi) {
            // past the range's edge: the branch ends on it, from between
            // the last point inside and this one, the speed fixed there
            let prev = self.points[n - 2].clone();
            self.points.pop();
            let edge = if last.rpm < lo { lo } else { hi };
            let frac = ((edge - prev.rpm) / (last.rpm - prev.rpm)).clamp(0.0, 1.0);
            let (za, zb) = (
                scaled(prev.x, prev.rpm, &self.sc),
                scaled(last.x, last.rpm, &self.sc),
            );
            self.z = [
                za[0] + frac * (zb[0] - za[0]),
                za[1] + frac * (zb[1] - za[1]),
                edge / self.sc[2],
            ];
            self.iter = 0;
            self.goal = Goal::Edge { rpm: edge };
            return;
        }
        if n >= self.ctl.max_points {
            return self.finish(format!(
                "{} points, the most a branch takes",
                self.ctl.max_points
            ));
        }
        let h = self.h;
        self.predict(&last, h);
    }

    fn accept_point(&mut self, p: Point) {
        self.corner = 0;
        self.points.push(p);
    }

    /// The test value of an event kind at a point.
    fn test_of(&self, kind: Kind, p: &Point) -> f64 {
        let t = tests(p.jacobian, p.multipliers);
        match kind {
            Kind::Fold => t[0],
            Kind::PeriodDoubling => t[1],
            Kind::NeimarkSacker => t[2],
            // the signature as a sign: the earlier point's count is +1
            Kind::Grazing => {
                let first = self.points.last().map_or(p.changes, |q| q.changes);
                if p.changes == first { 1.0 } else { -1.0 }
            }
            Kind::End => 1.0,
        }
    }

    /// The first event whose test changes sign between a and b: a
    /// grazing first (the multipliers can jump there, so the others are
    /// read on its either side), then a fold, a doubling, a torus.
    fn crossed(&self, a: &Point, b: &Point) -> Option<Kind> {
        if self.switched && self.points.len() == 1 {
            return None;
        }
        if a.changes != b.changes {
            return Some(Kind::Grazing);
        }
        let (ta, tb) = (
            tests(a.jacobian, a.multipliers),
            tests(b.jacobian, b.multipliers),
        );
        for (k, kind) in [Kind::Fold, Kind::PeriodDoubling, Kind::NeimarkSacker]
            .into_iter()
            .enumerate()
        {
            if ta[k].is_finite() && tb[k].is_finite() && (ta[k] > 0.0) != (tb[k] > 0.0) {
                return Some(kind);
            }
        }
        None
    }

    fn record(&mut self, kind: Kind, before: &Point, at: &Point, after_pt: &Point, note: &str) {
        let after = after_pt.stable();
        let [lo, hi] = self.ctl.range;
        if at.rpm < lo || at.rpm > hi {
            return;
        }
        let mut detail = String::new();
        let flip = (kind == Kind::PeriodDoubling).then(|| flip_vector(at.jacobian, &self.sc));
        // a fold or doubling test that jumps through 0 rather than
        // crossing it: the multipliers jump, at a grazing (MODEL.md §12),
        // where no multiplier is at ±1
        let target = if kind == Kind::Fold { 1.0 } else { -1.0 };
        // a torus needs det J = 1, which no orbit touching a flank has
        // (MODEL.md §12): one found is a jump of the test too
        let torus = kind == Kind::NeimarkSacker;
        let jumped = match kind {
            Kind::Fold | Kind::PeriodDoubling => (nearest(at, target) - target).abs() > JUMP,
            Kind::NeimarkSacker => (modulus(at.multipliers[0]) - 1.0).abs() > JUMP,
            _ => false,
        };
        let kind = if jumped { Kind::Grazing } else { kind };
        if jumped && torus {
            detail = format!(
                "the torus test jumps through 0 (|mu| {:.6}): the multipliers jump where the orbit touches a flank, the extremum nearest it {:.2e} m from it",
                modulus(at.multipliers[0]),
                at.graze_gap
            );
        } else if jumped {
            let what = if target > 0.0 {
                "fold"
            } else {
                "period doubling"
            };
            detail = format!(
                "the {what} test jumps through 0 (the multiplier nearest {target:+} is {:.6}): the multipliers jump where the orbit touches a flank, the extremum nearest it {:.2e} m from it; {what} at grazing",
                nearest(at, target),
                at.graze_gap
            );
        }
        match kind {
            _ if jumped => {}
            Kind::Fold => {
                detail = format!("a real multiplier through +1 ({:.6})", nearest(at, 1.0));
            }
            Kind::PeriodDoubling => {
                detail = format!("a real multiplier through -1 ({:.6})", nearest(at, -1.0));
            }
            Kind::NeimarkSacker => {
                detail = format!(
                    "a complex pair through |mu| = 1 ({:.6})",
                    modulus(at.multipliers[0])
                );
            }
            Kind::Grazing => {
                let (ta, tb) = (
                    tests(before.jacobian, before.multipliers),
                    tests(after_pt.jacobian, after_pt.multipliers),
                );
                let turned = (before.t[2] > 0.0) != (after_pt.t[2] > 0.0);
                detail = format!(
                    "contact changes per period {} -> {}, the extremum nearest a flank {:.2e} m from it",
                    before.changes, after_pt.changes, at.graze_gap
                );
                if turned || (ta[0] > 0.0) != (tb[0] > 0.0) {
                    detail += "; fold at grazing";
                } else if (ta[1] > 0.0) != (tb[1] > 0.0) {
                    detail += "; period doubling at grazing";
                }
            }
            Kind::End => {}
        }
        if !note.is_empty() {
            detail = format!("{detail} {note}");
        }
        self.events.push(Event {
            kind,
            at: at.clone(),
            stable_before: before.stable(),
            stable_after: after,
            detail,
            flip,
        });
    }
}

/// How far from ±1 a located fold's or doubling's multiplier may be
/// before the test is taken to have jumped (a smooth one is located to
/// ~1e-6 of it; the issue holds a fold's to 1e-3).
const JUMP: f64 = 1e-3;

/// The real multiplier nearest `target`.
/// How far a period-N point's half-period iterate lies from it (µm-scaled
/// units: `Scales`); 0 on an orbit of period N/2.
pub fn half_period_apart(p: &Point, period: u32, sc: &Scales) -> f64 {
    let half = (period / 2) as usize;
    let y = p.orbit[half - 1];
    ((y[0] - p.x[0]) / sc[0]).hypot((y[1] - p.x[1]) / sc[1])
}

/// Whether a period-N point is a fixed point of P_(N/2) too, to 1e-4.
pub fn on_half_period(p: &Point, period: u32, sc: &Scales) -> bool {
    half_period_apart(p, period, sc) < 1e-4
}

fn nearest(p: &Point, target: f64) -> f64 {
    let m = p.multipliers;
    let d = |z: [f64; 2]| (z[0] - target).hypot(z[1]);
    if d(m[0]) <= d(m[1]) { m[0][0] } else { m[1][0] }
}
