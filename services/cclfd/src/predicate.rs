//! Predicates as boolean classifiers over the state (the robot's end-effector pose and the items'
//! poses), and and / or / not expressions of them parsed from text.
//!
//! Classifiers (parameters from `config.json`, see [`crate::config::ConstraintKind`]):
//! - upright: the angle between the reference axis of the current orientation and the same axis
//!   of the upright orientation is below the threshold (degrees);
//! - height: the coordinate along the axis is at least `threshold` from the reference plane;
//! - over / under: the upper item is higher along the axis and within `threshold` of the lower
//!   item's vertical line;
//! - inside / outside: the item's projection on the plane normal to the axis is inside the
//!   perimeter polygon (even-odd rule) or not.
//!
//! Expressions: `upright(cup) and not over(laptop)`; `not` binds tightest, then `and`, then `or`;
//! parentheses group. An atom names a constraint of the config through its item:
//! `upright(x)`, `height(x)`, `over(x)` (the robot over x) or `over(a, b)`, `under(x)` /
//! `under(a, b)`, `inside(x)` / `outside(x)` (the robot against x's perimeter), or
//! `constraint(2)` by id. Item names are the config items' `name`s, `robot`, numeric ids, and any
//! aliases the caller adds (the 2018 configs name no items: the cup is the robot's hand, item 1).

use std::collections::BTreeMap;
use std::fmt;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{Axis, ConstraintKind, HeightDirection, TaskConfig};
use crate::data::Observation;
use crate::error::{EvalError, ParseError};

/// A position and orientation in the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseState {
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
}

/// What predicates are evaluated on.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// The robot's end effector (what the robot's id stands for).
    pub robot: PoseState,
    /// Tracked items by id.
    pub items: Vec<(u32, PoseState)>,
}

impl State {
    pub fn from_observation(o: &Observation) -> State {
        State {
            robot: PoseState {
                position: o.robot.position,
                orientation: o.robot.orientation,
            },
            items: o
                .items
                .iter()
                .map(|i| {
                    (
                        i.id,
                        PoseState {
                            position: i.position,
                            orientation: i.orientation,
                        },
                    )
                })
                .collect(),
        }
    }
}

/// Angle (degrees) between `axis` rotated by `upright` and by `current`.
pub fn upright_angle_deg(
    upright: &UnitQuaternion<f64>,
    current: &UnitQuaternion<f64>,
    axis: Axis,
) -> f64 {
    let a = upright * axis.unit();
    let b = current * axis.unit();
    a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Upright classifier: angle strictly below the threshold.
pub fn upright(
    upright: &UnitQuaternion<f64>,
    current: &UnitQuaternion<f64>,
    axis: Axis,
    threshold_deg: f64,
) -> bool {
    upright_angle_deg(upright, current, axis) < threshold_deg
}

/// Height classifier.
pub fn height(value: f64, reference: f64, threshold: f64, direction: HeightDirection) -> bool {
    let far = (value - reference).abs() >= threshold;
    match direction {
        HeightDirection::Either => far,
        HeightDirection::Above => value >= reference && far,
        HeightDirection::Below => value <= reference && far,
    }
}

fn plane(p: &Vector3<f64>, axis: Axis) -> [f64; 2] {
    match axis {
        Axis::X => [p.y, p.z],
        Axis::Y => [p.x, p.z],
        Axis::Z => [p.x, p.y],
    }
}

/// Over/under classifier: `above` higher along `axis` and within `threshold` of `below`'s line.
pub fn over_under(above: &Vector3<f64>, below: &Vector3<f64>, threshold: f64, axis: Axis) -> bool {
    let i = axis.index();
    if above[i] <= below[i] {
        return false;
    }
    let (a, b) = (plane(above, axis), plane(below, axis));
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < threshold
}

/// Point in polygon (even-odd rule).
pub fn inside_polygon(point: [f64; 2], polygon: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let n = polygon.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (pi, pj) = (polygon[i], polygon[j]);
        if (pi[1] > point[1]) != (pj[1] > point[1]) {
            let x = pj[0] + (point[1] - pj[1]) * (pi[0] - pj[0]) / (pi[1] - pj[1]);
            if point[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

fn pose_of(cfg: &TaskConfig, state: &State, id: u32) -> Result<PoseState, EvalError> {
    if cfg.is_robot(id) {
        return Ok(state.robot);
    }
    if let Some((_, p)) = state.items.iter().find(|(i, _)| *i == id) {
        return Ok(*p);
    }
    match cfg.item(id).and_then(|i| i.pose) {
        Some(p) => Ok(PoseState {
            position: p.translation(),
            orientation: p.rotation(),
        }),
        None => Err(EvalError::MissingItem { item: id }),
    }
}

/// Evaluates constraint `id` of `cfg` on `state`.
pub fn evaluate(cfg: &TaskConfig, id: u32, state: &State) -> Result<bool, EvalError> {
    let def = cfg
        .constraint(id)
        .ok_or(EvalError::UndefinedConstraint { id })?;
    Ok(match def.kind {
        ConstraintKind::Height {
            item,
            reference_height,
            threshold_distance,
            direction,
            axis,
        } => {
            let p = pose_of(cfg, state, item)?;
            height(
                p.position[axis.index()],
                reference_height,
                threshold_distance,
                direction,
            )
        }
        ConstraintKind::Upright {
            item,
            threshold_angle_deg,
            axis,
        } => {
            let up = cfg
                .upright_pose(item)
                .ok_or(EvalError::NoUprightPose { item })?
                .rotation();
            let p = pose_of(cfg, state, item)?;
            upright(&up, &p.orientation, axis, threshold_angle_deg)
        }
        ConstraintKind::OverUnder {
            above_item,
            below_item,
            threshold_distance,
            axis,
        } => {
            let a = pose_of(cfg, state, above_item)?;
            let b = pose_of(cfg, state, below_item)?;
            over_under(&a.position, &b.position, threshold_distance, axis)
        }
        ConstraintKind::Perimeter {
            perimeter_item,
            traversing_item,
            inside,
            axis,
        } => {
            let poly = cfg
                .item(perimeter_item)
                .and_then(|i| i.perimeter.as_ref())
                .ok_or(EvalError::MissingItem {
                    item: perimeter_item,
                })?;
            let p = pose_of(cfg, state, traversing_item)?;
            inside_polygon(plane(&p.position, axis), poly) == inside
        }
    })
}

/// Evaluates every constraint of `ids`; true when all hold.
pub fn all_hold(cfg: &TaskConfig, ids: &[u32], state: &State) -> Result<bool, EvalError> {
    for &id in ids {
        if !evaluate(cfg, id, state)? {
            return Ok(false);
        }
    }
    Ok(true)
}

/// A parsed predicate expression over the constraints of a config.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Expr {
    /// Constraint `id` of the config holds.
    Constraint(u32),
    Not(Box<Expr>),
    And(Box<Expr>, Box<Expr>),
    Or(Box<Expr>, Box<Expr>),
}

impl Expr {
    pub fn eval(&self, cfg: &TaskConfig, state: &State) -> Result<bool, EvalError> {
        Ok(match self {
            Expr::Constraint(id) => evaluate(cfg, *id, state)?,
            Expr::Not(e) => !e.eval(cfg, state)?,
            Expr::And(a, b) => a.eval(cfg, state)? && b.eval(cfg, state)?,
            Expr::Or(a, b) => a.eval(cfg, state)? || b.eval(cfg, state)?,
        })
    }

    /// Parses `text` against `cfg`; `aliases` adds item names (`"cup" -> 1`).
    pub fn parse(
        text: &str,
        cfg: &TaskConfig,
        aliases: &BTreeMap<String, u32>,
    ) -> Result<Expr, ParseError> {
        let tokens = lex(text)?;
        if tokens.is_empty() {
            return Err(ParseError::Empty);
        }
        let mut p = Parser {
            tokens,
            pos: 0,
            cfg,
            aliases,
            len: text.len(),
        };
        let e = p.or()?;
        if let Some(t) = p.tokens.get(p.pos) {
            return Err(ParseError::Trailing {
                offset: t.offset,
                rest: text[t.offset..].to_string(),
            });
        }
        Ok(e)
    }
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Expr::Constraint(id) => write!(f, "constraint({id})"),
            Expr::Not(e) => write!(f, "not {e}"),
            Expr::And(a, b) => write!(f, "({a} and {b})"),
            Expr::Or(a, b) => write!(f, "({a} or {b})"),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Number(u32),
    LParen,
    RParen,
    Comma,
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    offset: usize,
}

fn describe(t: Option<&Token>) -> String {
    match t.map(|t| &t.tok) {
        None => "end of input".into(),
        Some(Tok::Ident(s)) => format!("`{s}`"),
        Some(Tok::Number(n)) => format!("`{n}`"),
        Some(Tok::LParen) => "`(`".into(),
        Some(Tok::RParen) => "`)`".into(),
        Some(Tok::Comma) => "`,`".into(),
    }
}

fn lex(text: &str) -> Result<Vec<Token>, ParseError> {
    let mut out = Vec::new();
    let chars: Vec<(usize, char)> = text.char_indices().collect();
    let mut i = 0;
    while i < chars.len() {
        let (offset, c) = chars[i];
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        let single = match c {
            '(' => Some(Tok::LParen),
            ')' => Some(Tok::RParen),
            ',' => Some(Tok::Comma),
            _ => None,
        };
        if let Some(tok) = single {
            out.push(Token { tok, offset });
            i += 1;
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].1.is_ascii_alphanumeric() || chars[i].1 == '_') {
                i += 1;
            }
            let end = chars.get(i).map_or(text.len(), |c| c.0);
            out.push(Token {
                tok: Tok::Ident(text[chars[start].0..end].to_string()),
                offset,
            });
        } else if c.is_ascii_digit() {
            let start = i;
            while i < chars.len() && chars[i].1.is_ascii_digit() {
                i += 1;
            }
            let end = chars.get(i).map_or(text.len(), |c| c.0);
            let s = &text[chars[start].0..end];
            let n = s
                .parse()
                .map_err(|_| ParseError::UnexpectedChar { offset, found: c })?;
            out.push(Token {
                tok: Tok::Number(n),
                offset,
            });
        } else {
            return Err(ParseError::UnexpectedChar { offset, found: c });
        }
    }
    Ok(out)
}

struct Parser<'a> {
    tokens: Vec<Token>,
    pos: usize,
    cfg: &'a TaskConfig,
    aliases: &'a BTreeMap<String, u32>,
    len: usize,
}

impl Parser<'_> {
    fn peek_keyword(&self, kw: &str) -> bool {
        matches!(self.tokens.get(self.pos), Some(Token { tok: Tok::Ident(s), .. }) if s == kw)
    }

    fn offset(&self) -> usize {
        self.tokens.get(self.pos).map_or(self.len, |t| t.offset)
    }

    fn expect(&mut self, want: Tok, what: &str) -> Result<(), ParseError> {
        match self.tokens.get(self.pos) {
            Some(t) if t.tok == want => {
                self.pos += 1;
                Ok(())
            }
            other => Err(ParseError::Expected {
                offset: self.offset(),
                expected: what.into(),
                found: describe(other),
            }),
        }
    }

    fn or(&mut self) -> Result<Expr, ParseError> {
        let mut e = self.and()?;
        while self.peek_keyword("or") {
            self.pos += 1;
            e = Expr::Or(Box::new(e), Box::new(self.and()?));
        }
        Ok(e)
    }

    fn and(&mut self) -> Result<Expr, ParseError> {
        let mut e = self.unary()?;
        while self.peek_keyword("and") {
            self.pos += 1;
            e = Expr::And(Box::new(e), Box::new(self.unary()?));
        }
        Ok(e)
    }

    fn unary(&mut self) -> Result<Expr, ParseError> {
        if self.peek_keyword("not") {
            self.pos += 1;
            return Ok(Expr::Not(Box::new(self.unary()?)));
        }
        if matches!(
            self.tokens.get(self.pos),
            Some(Token {
                tok: Tok::LParen,
                ..
            })
        ) {
            self.pos += 1;
            let e = self.or()?;
            self.expect(Tok::RParen, "`)`")?;
            return Ok(e);
        }
        self.atom()
    }

    fn name_id(&self, t: &Token) -> Result<u32, ParseError> {
        match &t.tok {
            Tok::Number(n) => Ok(*n),
            Tok::Ident(s) => {
                if let Some(id) = self.aliases.get(s) {
                    return Ok(*id);
                }
                if s == "robot" {
                    if let Some(r) = self.cfg.robot() {
                        return Ok(r.id);
                    }
                }
                self.cfg
                    .items
                    .iter()
                    .find(|i| i.name.as_deref() == Some(s.as_str()))
                    .map(|i| i.id)
                    .ok_or_else(|| ParseError::UnknownName {
                        offset: t.offset,
                        name: s.clone(),
                    })
            }
            _ => Err(ParseError::Expected {
                offset: t.offset,
                expected: "a name".into(),
                found: describe(Some(t)),
            }),
        }
    }

    fn atom(&mut self) -> Result<Expr, ParseError> {
        let head = self.tokens.get(self.pos).cloned();
        let (name, offset) = match &head {
            Some(Token {
                tok: Tok::Ident(s),
                offset,
            }) if !matches!(s.as_str(), "and" | "or" | "not") => (s.clone(), *offset),
            other => {
                return Err(ParseError::Expected {
                    offset: self.offset(),
                    expected: "a predicate".into(),
                    found: describe(other.as_ref()),
                })
            }
        };
        if !matches!(
            name.as_str(),
            "upright" | "height" | "over" | "under" | "inside" | "outside" | "constraint"
        ) {
            return Err(ParseError::UnknownPredicate { offset, name });
        }
        self.pos += 1;
        self.expect(Tok::LParen, "`(`")?;
        let mut args = Vec::new();
        loop {
            let t = self
                .tokens
                .get(self.pos)
                .cloned()
                .ok_or(ParseError::Expected {
                    offset: self.len,
                    expected: "an argument".into(),
                    found: "end of input".into(),
                })?;
            args.push(t);
            self.pos += 1;
            if matches!(
                self.tokens.get(self.pos),
                Some(Token {
                    tok: Tok::Comma,
                    ..
                })
            ) {
                self.pos += 1;
                continue;
            }
            break;
        }
        self.expect(Tok::RParen, "`)` or `,`")?;
        let max_args = if matches!(name.as_str(), "over" | "under") {
            2
        } else {
            1
        };
        if args.len() > max_args {
            return Err(ParseError::Expected {
                offset: args[max_args].offset,
                expected: format!("at most {max_args} argument(s) to {name}"),
                found: describe(args.get(max_args)),
            });
        }
        if name == "constraint" {
            let id = match args[0].tok {
                Tok::Number(n) => n,
                _ => {
                    return Err(ParseError::Expected {
                        offset: args[0].offset,
                        expected: "a constraint id".into(),
                        found: describe(args.first()),
                    })
                }
            };
            return match self.cfg.constraint(id) {
                Some(_) => Ok(Expr::Constraint(id)),
                None => Err(ParseError::NoDefinition {
                    offset: args[0].offset,
                    predicate: "constraint".into(),
                    name: id.to_string(),
                }),
            };
        }
        let ids = args
            .iter()
            .map(|a| self.name_id(a))
            .collect::<Result<Vec<u32>, _>>()?;
        let robot = self.cfg.robot().map_or(0, |r| r.id);
        let label = args
            .iter()
            .map(|a| describe(Some(a)).trim_matches('`').to_string())
            .collect::<Vec<_>>()
            .join(", ");
        let none = || ParseError::NoDefinition {
            offset: args[0].offset,
            predicate: name.clone(),
            name: label.clone(),
        };
        let find = |f: &dyn Fn(&ConstraintKind) -> Option<bool>| -> Option<Expr> {
            self.cfg.constraints.iter().find_map(|c| {
                f(&c.kind).map(|positive| {
                    if positive {
                        Expr::Constraint(c.id)
                    } else {
                        Expr::Not(Box::new(Expr::Constraint(c.id)))
                    }
                })
            })
        };
        let x = ids[0];
        let expr = match name.as_str() {
            "upright" => find(&|k| {
                matches!(k, ConstraintKind::Upright { item, .. } if *item == x).then_some(true)
            }),
            "height" => find(&|k| {
                matches!(k, ConstraintKind::Height { item, .. } if *item == x).then_some(true)
            }),
            "over" | "under" => {
                let (mut above, mut below) = if ids.len() == 2 {
                    (ids[0], ids[1])
                } else {
                    (robot, x)
                };
                if name == "under" {
                    std::mem::swap(&mut above, &mut below);
                }
                find(&|k| {
                    matches!(k, ConstraintKind::OverUnder { above_item, below_item, .. }
                        if *above_item == above && *below_item == below)
                    .then_some(true)
                })
            }
            _ => {
                let want_inside = name == "inside";
                find(&|k| match k {
                    ConstraintKind::Perimeter {
                        perimeter_item,
                        traversing_item,
                        inside,
                        ..
                    } if *perimeter_item == x && *traversing_item == robot => {
                        Some(*inside == want_inside)
                    }
                    _ => None,
                })
            }
        };
        expr.ok_or_else(none)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::path::Path;

    const CONFIG: &str = r#"{"constraints": [
      {"class": "UprightConstraint", "init_args": {"id": 2, "item": 1, "threshold_angle": 20, "axis": "x"}},
      {"class": "HeightConstraint", "init_args": {"id": 1, "item": 1, "reference_height": 0.0, "threshold_distance": 0.25}},
      {"class": "OverUnderConstraint", "init_args": {"id": 3, "above_item": 1, "below_item": 7, "threshold_distance": 0.1}},
      {"class": "PerimeterConstraint", "init_args": {"id": 4, "perimeter_item": 8, "traversing_item": 1}}],
      "items": [
      {"class": "StaticObject", "init_args": {"id": 7, "name": "laptop", "pose": {"position": [0.7, 0.0, -0.2], "orientation": [0, 0, 0, 1]}}},
      {"class": "StaticObject", "init_args": {"id": 8, "name": "zone", "perimeter": [[0.5, -0.1], [0.9, -0.1], [0.9, 0.1], [0.5, 0.1]]}}],
      "robots": [{"class": "SawyerRobot", "init_args": {"id": 1, "upright_pose":
        {"position": [0.6, -0.4, 0.16], "orientation": [0.0, 0.0, 0.0, 1.0]}}}]}"#;

    fn cfg() -> TaskConfig {
        crate::config::from_str(Path::new("c.json"), CONFIG).unwrap()
    }

    fn state(p: [f64; 3], roll_about_y_deg: f64) -> State {
        State {
            robot: PoseState {
                position: Vector3::from(p),
                orientation: UnitQuaternion::from_euler_angles(
                    0.0,
                    roll_about_y_deg.to_radians(),
                    0.0,
                ),
            },
            items: vec![],
        }
    }

    #[test]
    fn upright_measures_the_reference_axis_angle() {
        let up = UnitQuaternion::identity();
        let tilted = UnitQuaternion::from_euler_angles(0.0, 19.0f64.to_radians(), 0.0);
        assert!((upright_angle_deg(&up, &tilted, Axis::X) - 19.0).abs() < 1e-9);
        assert!(upright(&up, &tilted, Axis::X, 20.0));
        assert!(!upright(&up, &tilted, Axis::X, 18.9));
        // A rotation about the reference axis itself does not tip it.
        let spun = UnitQuaternion::from_euler_angles(1.0, 0.0, 0.0);
        assert!(upright_angle_deg(&up, &spun, Axis::X) < 1e-9);
        assert!((upright_angle_deg(&up, &spun, Axis::Z) - 1.0f64.to_degrees()).abs() < 1e-9);
    }

    #[test]
    fn height_over_and_perimeter_classify() {
        assert!(height(0.3, 0.0, 0.25, HeightDirection::Either));
        assert!(height(-0.3, 0.0, 0.25, HeightDirection::Either));
        assert!(!height(-0.3, 0.0, 0.25, HeightDirection::Above));
        assert!(height(-0.3, 0.0, 0.25, HeightDirection::Below));
        assert!(!height(0.2, 0.0, 0.25, HeightDirection::Above));
        let below = Vector3::new(0.7, 0.0, -0.2);
        assert!(over_under(
            &Vector3::new(0.75, 0.05, 0.0),
            &below,
            0.1,
            Axis::Z
        ));
        assert!(!over_under(
            &Vector3::new(0.8, 0.1, 0.0),
            &below,
            0.1,
            Axis::Z
        ));
        assert!(!over_under(
            &Vector3::new(0.7, 0.0, -0.3),
            &below,
            0.1,
            Axis::Z
        ));
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!(inside_polygon([0.5, 0.5], &square));
        assert!(!inside_polygon([1.5, 0.5], &square));
    }

    #[test]
    fn constraints_evaluate_on_states_with_static_items() {
        let c = cfg();
        let s = state([0.72, 0.0, 0.3], 10.0);
        assert!(evaluate(&c, 1, &s).unwrap());
        assert!(evaluate(&c, 2, &s).unwrap());
        assert!(evaluate(&c, 3, &s).unwrap());
        assert!(evaluate(&c, 4, &s).unwrap());
        let s = state([0.3, 0.5, 0.1], 30.0);
        assert!(!evaluate(&c, 1, &s).unwrap());
        assert!(!evaluate(&c, 2, &s).unwrap());
        assert!(!evaluate(&c, 3, &s).unwrap());
        assert!(!evaluate(&c, 4, &s).unwrap());
        assert_eq!(
            evaluate(&c, 9, &s),
            Err(EvalError::UndefinedConstraint { id: 9 })
        );
    }

    #[test]
    fn expressions_parse_with_precedence_and_evaluate() {
        let c = cfg();
        let aliases: BTreeMap<String, u32> = [("cup".to_string(), 1)].into_iter().collect();
        let e = Expr::parse("upright(cup) and not over(laptop)", &c, &aliases).unwrap();
        assert_eq!(
            e,
            Expr::And(
                Box::new(Expr::Constraint(2)),
                Box::new(Expr::Not(Box::new(Expr::Constraint(3))))
            )
        );
        // not > and > or.
        let e = Expr::parse(
            "height(robot) or upright(1) and not inside(zone)",
            &c,
            &aliases,
        )
        .unwrap();
        assert_eq!(
            e.to_string(),
            "(constraint(1) or (constraint(2) and not constraint(4)))"
        );
        let e = Expr::parse(
            "(height(cup) or upright(cup)) and constraint(4)",
            &c,
            &aliases,
        )
        .unwrap();
        assert_eq!(
            e.to_string(),
            "((constraint(1) or constraint(2)) and constraint(4))"
        );
        assert_eq!(
            Expr::parse("outside(zone)", &c, &aliases).unwrap(),
            Expr::Not(Box::new(Expr::Constraint(4)))
        );
        assert_eq!(
            Expr::parse("under(laptop, cup)", &c, &aliases).unwrap(),
            Expr::Constraint(3)
        );
        let upright_not_over =
            Expr::parse("upright(cup) and not over(laptop)", &c, &aliases).unwrap();
        assert!(!upright_not_over
            .eval(&c, &state([0.72, 0.0, 0.3], 10.0))
            .unwrap());
        assert!(upright_not_over
            .eval(&c, &state([0.3, 0.5, 0.3], 10.0))
            .unwrap());
        assert!(!upright_not_over
            .eval(&c, &state([0.3, 0.5, 0.3], 40.0))
            .unwrap());
    }

    #[test]
    fn parse_errors_are_named_with_offsets() {
        let c = cfg();
        let none = BTreeMap::new();
        let p = |t: &str| Expr::parse(t, &c, &none).unwrap_err();
        assert_eq!(p("  "), ParseError::Empty);
        assert_eq!(
            p("upright(robot) & height(robot)"),
            ParseError::UnexpectedChar {
                offset: 15,
                found: '&'
            }
        );
        assert_eq!(
            p("tilted(robot)"),
            ParseError::UnknownPredicate {
                offset: 0,
                name: "tilted".into()
            }
        );
        assert_eq!(
            p("upright(cup)"),
            ParseError::UnknownName {
                offset: 8,
                name: "cup".into()
            }
        );
        assert_eq!(
            p("upright(laptop)"),
            ParseError::NoDefinition {
                offset: 8,
                predicate: "upright".into(),
                name: "laptop".into()
            }
        );
        assert_eq!(
            p("upright(robot"),
            ParseError::Expected {
                offset: 13,
                expected: "`)` or `,`".into(),
                found: "end of input".into()
            }
        );
        assert_eq!(
            p("upright(robot) and"),
            ParseError::Expected {
                offset: 18,
                expected: "a predicate".into(),
                found: "end of input".into()
            }
        );
        assert_eq!(
            p("upright(robot) height(robot)"),
            ParseError::Trailing {
                offset: 15,
                rest: "height(robot)".into()
            }
        );
        assert_eq!(
            p("constraint(12)"),
            ParseError::NoDefinition {
                offset: 11,
                predicate: "constraint".into(),
                name: "12".into()
            }
        );
        assert!(matches!(
            p("(upright(robot)"),
            ParseError::Expected { offset: 15, .. }
        ));
    }
}
