//! The canonical printer: a syntax tree back to `.gpm` source, with upper-case keywords,
//! two-space indentation, one statement per line, and only the parentheses precedence needs.
//! Contract (tested on the corpus and the examples): for any tree `t` produced by
//! [`crate::parse`] without errors, `parse(print(t))` gives `t` again, modulo spans.

use crate::ast::*;
use std::fmt::Write as _;

/// Prints a whole file.
pub fn print(file: &File) -> String {
    let mut p = Printer::default();
    for (i, item) in file.items.iter().enumerate() {
        if i > 0 {
            p.out.push('\n');
        }
        p.item(item);
    }
    p.out
}

/// Prints one expression (in equation context: a top-level `=` comparison is parenthesised).
pub fn print_expr(expr: &Expr) -> String {
    let mut p = Printer::default();
    p.expr(expr, 0, false);
    p.out
}

#[derive(Default)]
struct Printer {
    out: String,
    indent: usize,
}

// Binding power of each form, loosest first (see `ast::expr`).
const OR: u8 = 1;
const AND: u8 = 2;
const NOT: u8 = 3;
const CMP: u8 = 4;
const ADD: u8 = 5;
const MUL: u8 = 6;
const NEG: u8 = 7;
const POW: u8 = 8;
const ATOM: u8 = 9;

fn binary_power(op: BinaryOp) -> u8 {
    match op {
        BinaryOp::Or => OR,
        BinaryOp::And => AND,
        BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge => {
            CMP
        }
        BinaryOp::Add | BinaryOp::Sub => ADD,
        BinaryOp::Mul | BinaryOp::Div => MUL,
        BinaryOp::Pow => POW,
    }
}

fn power(e: &Expr) -> u8 {
    match &e.kind {
        ExprKind::Unary {
            op: UnaryOp::Not, ..
        } => NOT,
        ExprKind::Unary { .. } => NEG,
        ExprKind::Binary { op, .. } => binary_power(*op),
        _ => ATOM,
    }
}

/// A number in a form the grammar reads back exactly (shortest round-trip representation).
fn number(value: f64) -> String {
    let s = if value.fract() == 0.0 && value.abs() < 1e15 {
        format!("{}", value as i64)
    } else {
        format!("{value:?}")
    };
    if value < 0.0 { format!("({s})") } else { s }
}

fn string(value: &str) -> String {
    format!("\"{}\"", value.replace('"', "\"\""))
}

impl Printer {
    fn line(&mut self, text: &str) {
        for _ in 0..self.indent {
            self.out.push_str("  ");
        }
        self.out.push_str(text);
        self.out.push('\n');
    }

    fn nested(&mut self, f: impl FnOnce(&mut Self)) {
        self.indent += 1;
        f(self);
        self.indent -= 1;
    }

    // ------------------------------------------------------------ items

    fn item(&mut self, item: &Item) {
        match item {
            Item::Use(u) => self.line(&format!("USE {};", string(&u.path.value))),
            Item::Types(t) => {
                self.line("TYPE");
                self.nested(|p| {
                    for d in &t.types {
                        let mut s = format!(
                            "{} = {} : {} : {}",
                            d.name.name,
                            p.expr_text(&d.default),
                            p.expr_text(&d.lower),
                            p.expr_text(&d.upper)
                        );
                        if let Some(u) = &d.unit {
                            let _ = write!(s, " UNIT = {}", string(&u.value));
                        }
                        p.line(&s);
                    }
                });
                self.line("END");
            }
            Item::PortType(pt) => {
                self.line(&format!("PORT_TYPE {}", pt.name.name));
                self.nested(|p| pt.members.iter().for_each(|d| p.var_decl(d)));
                self.line("END");
            }
            Item::Model(m) => {
                let mut head = format!("MODEL {}", m.name.name);
                if let Some(base) = &m.extends {
                    let _ = write!(head, " EXTENDS {}", base.name);
                }
                self.line(&head);
                self.nested(|p| m.sections.iter().for_each(|s| p.model_section(s)));
                self.line("END");
            }
            Item::Process(pr) => {
                self.line(&format!("PROCESS {}", pr.name.name));
                self.nested(|p| pr.sections.iter().for_each(|s| p.process_section(s)));
                self.line("END");
            }
        }
    }

    fn section<T>(
        &mut self,
        keyword: &str,
        section: &Section<T>,
        mut item: impl FnMut(&mut Self, &T),
    ) {
        self.line(keyword);
        self.nested(|p| section.items.iter().for_each(|i| item(p, i)));
    }

    fn model_section(&mut self, s: &ModelSection) {
        match s {
            ModelSection::Parameter(s) => self.section("PARAMETER", s, Self::param_decl),
            ModelSection::Variable(s) => self.section("VARIABLE", s, Self::var_decl),
            ModelSection::Port(s) => self.section("PORT", s, Self::port_decl),
            ModelSection::Unit(s) => self.section("UNIT", s, Self::unit_decl),
            ModelSection::Set(s) => self.section("SET", s, Self::spec),
            ModelSection::Equation(s) => self.section("EQUATION", s, Self::equation),
            ModelSection::Topology(s) => self.section("TOPOLOGY", s, Self::topology_item),
            ModelSection::Selector(s) => self.section("SELECTOR", s, Self::selector_decl),
        }
    }

    fn process_section(&mut self, s: &ProcessSection) {
        match s {
            ProcessSection::Unit(s) => self.section("UNIT", s, Self::unit_decl),
            ProcessSection::Set(s) => self.section("SET", s, Self::spec),
            ProcessSection::Assign(s) => self.section("ASSIGN", s, Self::spec),
            ProcessSection::Preset(s) => self.section("PRESET", s, Self::spec),
            ProcessSection::InitialSelector(s) => self.section("INITIALSELECTOR", s, Self::spec),
            ProcessSection::SolutionParameters(s) => {
                self.section("SOLUTIONPARAMETERS", s, Self::spec)
            }
            ProcessSection::Initial(i) => match &i.kind {
                InitialKind::SteadyState => self.line("INITIAL STEADY_STATE"),
                InitialKind::Equations(eqs) => {
                    self.line("INITIAL");
                    self.nested(|p| eqs.iter().for_each(|e| p.equation(e)));
                }
            },
            ProcessSection::Controller(c) => self.controller(c),
            ProcessSection::Schedule(s) => {
                self.line("SCHEDULE");
                self.nested(|p| p.task(&s.task));
            }
        }
    }

    // ------------------------------------------------------------ declarations

    fn decl_head(&self, names: &[Ident], dims: Option<&Vec<Expr>>) -> String {
        let names: Vec<&str> = names.iter().map(|n| n.name.as_str()).collect();
        let mut s = format!("{} AS ", names.join(", "));
        if let Some(dims) = dims {
            let _ = write!(s, "ARRAY({}) OF ", self.exprs_text(dims));
        }
        s
    }

    fn attrs(&self, s: &mut String, attrs: &[Attr]) {
        for a in attrs {
            let _ = match &a.kind {
                AttrKind::Default(e) => write!(s, " DEFAULT {}", self.expr_text(e)),
                AttrKind::Lower(e) => write!(s, " LOWER {}", self.expr_text(e)),
                AttrKind::Upper(e) => write!(s, " UPPER {}", self.expr_text(e)),
                AttrKind::Unit(u) => write!(s, " UNIT = {}", string(&u.value)),
            };
        }
    }

    fn param_decl(&mut self, d: &ParamDecl) {
        let mut s = self.decl_head(&d.names, d.dims.as_ref());
        s.push_str(d.kind.keyword());
        self.attrs(&mut s, &d.attrs);
        self.line(&s);
    }

    fn var_decl(&mut self, d: &VarDecl) {
        let mut s = self.decl_head(&d.names, d.dims.as_ref());
        s.push_str(&d.type_name.name);
        self.attrs(&mut s, &d.attrs);
        self.line(&s);
    }

    fn port_decl(&mut self, d: &PortDecl) {
        let mut s = self.decl_head(&d.names, d.dims.as_ref());
        s.push_str(match d.direction {
            PortDirection::Inlet => "INLET ",
            PortDirection::Outlet => "OUTLET ",
        });
        s.push_str(&d.port_type.name);
        self.line(&s);
    }

    fn selector_decl(&mut self, d: &SelectorDecl) {
        let names: Vec<&str> = d.names.iter().map(|n| n.name.as_str()).collect();
        let states: Vec<&str> = d.states.iter().map(|n| n.name.as_str()).collect();
        let mut s = format!("{} AS ({})", names.join(", "), states.join(", "));
        if let Some(default) = &d.default {
            let _ = write!(s, " DEFAULT {}", default.name);
        }
        self.line(&s);
    }

    fn unit_decl(&mut self, d: &UnitDecl) {
        let mut s = self.decl_head(&d.names, d.dims.as_ref());
        s.push_str(&d.model.name);
        self.line(&s);
    }

    // ------------------------------------------------------------ statements

    fn spec(&mut self, s: &Spec) {
        match &s.kind {
            SpecKind::Assign { target, value } => {
                let text = format!("{} := {};", self.path_text(target), self.expr_text(value));
                self.line(&text);
            }
            SpecKind::Within { scope, body } => {
                let text = format!("WITHIN {} DO", self.path_text(scope));
                self.line(&text);
                self.nested(|p| body.iter().for_each(|s| p.spec(s)));
                self.line("END");
            }
        }
    }

    fn topology_item(&mut self, item: &TopologyItem) {
        match item {
            TopologyItem::Connection(c) => {
                let text = format!("{} -> {};", self.path_text(&c.from), self.path_text(&c.to));
                self.line(&text);
            }
            TopologyItem::For(l) => {
                let text = self.for_header(&l.index, &l.from, &l.to, l.step.as_ref());
                self.line(&text);
                self.nested(|p| l.body.iter().for_each(|i| p.topology_item(i)));
                self.line("END");
            }
        }
    }

    /// `FOR i := from TO to [STEP step] DO`
    fn for_header(&self, index: &Ident, from: &Expr, to: &Expr, step: Option<&Expr>) -> String {
        let mut text = format!(
            "FOR {} := {} TO {}",
            index.name,
            self.expr_text(from),
            self.expr_text(to)
        );
        if let Some(step) = step {
            let _ = write!(text, " STEP {}", self.expr_text(step));
        }
        text.push_str(" DO");
        text
    }

    fn equation(&mut self, e: &Equation) {
        match &e.kind {
            EquationKind::Simple { lhs, rhs } => {
                let text = format!("{} = {};", self.expr_text(lhs), self.expr_text(rhs));
                self.line(&text);
            }
            EquationKind::For {
                index,
                from,
                to,
                step,
                body,
            } => {
                let text = self.for_header(index, from, to, step.as_ref());
                self.line(&text);
                self.nested(|p| body.iter().for_each(|e| p.equation(e)));
                self.line("END");
            }
            EquationKind::If {
                condition,
                then_body,
                else_body,
            } => {
                let text = format!("IF {} THEN", self.cond_text(condition));
                self.line(&text);
                self.nested(|p| then_body.iter().for_each(|e| p.equation(e)));
                if let Some(else_body) = else_body {
                    self.line("ELSE");
                    self.nested(|p| else_body.iter().for_each(|e| p.equation(e)));
                }
                self.line("END");
            }
            EquationKind::Within { scope, body } => {
                let text = format!("WITHIN {} DO", self.path_text(scope));
                self.line(&text);
                self.nested(|p| body.iter().for_each(|e| p.equation(e)));
                self.line("END");
            }
            EquationKind::Case { selector, branches } => {
                let text = format!("CASE {} OF", self.path_text(selector));
                self.line(&text);
                self.nested(|p| branches.iter().for_each(|b| p.when_branch(b)));
                self.line("END");
            }
        }
    }

    fn when_branch(&mut self, b: &WhenBranch) {
        self.line(&format!("WHEN {} :", b.state.name));
        self.nested(|p| {
            b.equations.iter().for_each(|e| p.equation(e));
            for s in &b.switches {
                let text = format!("SWITCH TO {} IF {};", s.to.name, p.cond_text(&s.condition));
                p.line(&text);
            }
        });
    }

    // ------------------------------------------------------------ controller and schedule

    fn controller(&mut self, c: &Controller) {
        self.line(&format!("CONTROLLER {}", c.name.name));
        self.nested(|p| {
            for item in &c.items {
                match &item.kind {
                    ControllerItemKind::Sample(e) => p.line(&format!("SAMPLE {};", p.expr_text(e))),
                    ControllerItemKind::Prediction(e) => {
                        p.line(&format!("PREDICTION {};", p.expr_text(e)));
                    }
                    ControllerItemKind::Control(e) => {
                        p.line(&format!("CONTROL {};", p.expr_text(e)))
                    }
                    ControllerItemKind::Options(specs) => {
                        p.line("OPTIONS");
                        p.nested(|p| specs.iter().for_each(|s| p.spec(s)));
                    }
                    ControllerItemKind::Variable {
                        role,
                        variable,
                        attrs,
                    } => {
                        let mut s = format!("{} {}", role.keyword(), p.path_text(variable));
                        for a in attrs {
                            let _ = match &a.kind {
                                ControlAttrKind::Lower(e) => write!(s, " LOWER {}", p.expr_text(e)),
                                ControlAttrKind::Upper(e) => write!(s, " UPPER {}", p.expr_text(e)),
                                ControlAttrKind::Rate(e) => write!(s, " RATE {}", p.expr_text(e)),
                                ControlAttrKind::MoveWeight(e) => {
                                    write!(s, " MOVE_WEIGHT {}", p.expr_text(e))
                                }
                                ControlAttrKind::Weight(e) => {
                                    write!(s, " WEIGHT {}", p.expr_text(e))
                                }
                                ControlAttrKind::Soft(e) => write!(s, " SOFT {}", p.expr_text(e)),
                                ControlAttrKind::Target { name, value } => {
                                    write!(s, " TARGET {} := {}", name.name, p.expr_text(value))
                                }
                            };
                        }
                        s.push(';');
                        p.line(&s);
                    }
                }
            }
        });
        self.line("END");
    }

    fn task(&mut self, t: &Task) {
        match &t.kind {
            TaskKind::Sequence(tasks) => {
                self.line("SEQUENCE");
                self.nested(|p| tasks.iter().for_each(|t| p.task(t)));
                self.line("END");
            }
            TaskKind::ContinueFor(e) => self.line(&format!("CONTINUE FOR {}", self.expr_text(e))),
            TaskKind::ContinueUntil(e) => {
                self.line(&format!("CONTINUE UNTIL {}", self.cond_text(e)))
            }
            TaskKind::Reset(specs) => {
                self.line("RESET");
                self.nested(|p| specs.iter().for_each(|s| p.spec(s)));
                self.line("END");
            }
            TaskKind::Linearise(l) => {
                self.line(&format!("LINEARISE {}", l.name.name));
                self.nested(|p| {
                    for item in &l.items {
                        let text = match &item.kind {
                            LinItemKind::Inputs(paths) => {
                                format!("INPUTS {};", p.paths_text(paths))
                            }
                            LinItemKind::Outputs(paths) => {
                                format!("OUTPUTS {};", p.paths_text(paths))
                            }
                            LinItemKind::File(f) => format!("FILE {};", string(&f.value)),
                        };
                        p.line(&text);
                    }
                });
                self.line("END");
            }
            TaskKind::Activate(c) => self.line(&format!("ACTIVATE {}", c.name)),
            TaskKind::Deactivate(c) => self.line(&format!("DEACTIVATE {}", c.name)),
            TaskKind::Message(m) => self.line(&format!("MESSAGE {}", string(&m.value))),
            TaskKind::Stop => self.line("STOP"),
        }
    }

    // ------------------------------------------------------------ expressions

    fn expr_text(&self, e: &Expr) -> String {
        let mut p = Printer::default();
        p.expr(e, 0, false);
        p.out
    }

    fn cond_text(&self, e: &Expr) -> String {
        let mut p = Printer::default();
        p.expr(e, 0, true);
        p.out
    }

    fn exprs_text(&self, es: &[Expr]) -> String {
        let texts: Vec<String> = es.iter().map(|e| self.expr_text(e)).collect();
        texts.join(", ")
    }

    fn path_text(&self, path: &Path) -> String {
        let mut p = Printer::default();
        p.path(path);
        p.out
    }

    fn paths_text(&self, paths: &[Path]) -> String {
        let texts: Vec<String> = paths.iter().map(|x| self.path_text(x)).collect();
        texts.join(", ")
    }

    fn path(&mut self, path: &Path) {
        for (i, seg) in path.segments.iter().enumerate() {
            if i > 0 {
                self.out.push('.');
            }
            self.out.push_str(&seg.name.name);
            if !seg.indices.is_empty() {
                let text = self.exprs_text(&seg.indices);
                let _ = write!(self.out, "({text})");
            }
        }
    }

    /// Prints `e`, parenthesised if it binds looser than `min`. In equation context
    /// (`cond == false`) an `=` comparison is always parenthesised, since `=` there would be
    /// read as the equation's own.
    fn expr(&mut self, e: &Expr, min: u8, cond: bool) {
        let is_eq = matches!(
            e.kind,
            ExprKind::Binary {
                op: BinaryOp::Eq,
                ..
            }
        );
        if power(e) < min || (is_eq && !cond) {
            self.out.push('(');
            self.expr(e, 0, true);
            self.out.push(')');
            return;
        }
        match &e.kind {
            ExprKind::Number(v) => self.out.push_str(&number(*v)),
            ExprKind::String(s) => self.out.push_str(&string(s)),
            ExprKind::Bool(b) => self.out.push_str(if *b { "TRUE" } else { "FALSE" }),
            ExprKind::Time => self.out.push_str("TIME"),
            ExprKind::Path(p) => self.path(p),
            ExprKind::Derivative(p) => {
                self.out.push('$');
                self.path(p);
            }
            ExprKind::Unary { op, operand } => {
                let (symbol, own) = match op {
                    UnaryOp::Neg => ("-", NEG),
                    UnaryOp::Plus => ("+", NEG),
                    UnaryOp::Not => ("NOT ", NOT),
                };
                self.out.push_str(symbol);
                if matches!(
                    operand.kind,
                    ExprKind::Unary {
                        op: UnaryOp::Neg | UnaryOp::Plus,
                        ..
                    }
                ) {
                    self.out.push(' ');
                }
                self.expr(operand, own, cond);
            }
            ExprKind::Binary { op, lhs, rhs } => {
                let own = binary_power(*op);
                let (left_min, right_min) = match own {
                    POW => (POW + 1, POW),
                    CMP => (CMP + 1, CMP + 1),
                    _ => (own, own + 1),
                };
                self.expr(lhs, left_min, cond);
                let _ = write!(self.out, " {} ", op.symbol());
                self.expr(rhs, right_min, cond);
            }
            ExprKind::Call { function, args, .. } => {
                let text = self.exprs_text(args);
                let _ = write!(self.out, "{}({text})", function.keyword());
            }
            ExprKind::Reduce { op, operand, .. } => {
                let text = self.expr_text(operand);
                let _ = write!(self.out, "{}({text})", op.keyword());
            }
        }
    }
}
