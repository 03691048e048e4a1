//! Builds the syntax tree from pest pairs. Every function here takes a pair of one grammar rule
//! and returns the matching AST node; a grammar/walker mismatch is a bug and panics with an
//! `invariant:` message (the corpus tests exercise every rule). Block nesting is bounded
//! ([`MAX_BLOCK_DEPTH`]) so that building, printing and dropping the tree cannot overflow the
//! stack.

use super::Rule;
use crate::ast::*;
use crate::diagnostic::{Diagnostic, codes};
use crate::source::FileId;
use crate::span::Span;
use pest::iterators::Pair;

/// The grammar's whitespace characters.
const WHITESPACE: [u8; 4] = [b' ', b'\t', b'\r', b'\n'];

/// Deepest nesting of `FOR`/`IF`/`WITHIN`/`SEQUENCE` blocks accepted.
pub(crate) const MAX_BLOCK_DEPTH: u32 = 64;

/// Turns pairs into AST nodes. `base` is the byte offset of the parsed text in the file (the
/// recovering driver parses slices of the file).
pub(crate) struct Builder<'d> {
    pub(crate) file: FileId,
    pub(crate) base: usize,
    pub(crate) diags: &'d mut Vec<Diagnostic>,
    depth: u32,
}

fn next<'i>(inner: &mut impl Iterator<Item = Pair<'i, Rule>>, what: &str) -> Pair<'i, Rule> {
    inner
        .next()
        .unwrap_or_else(|| panic!("invariant: the grammar guarantees {what}"))
}

impl<'d> Builder<'d> {
    pub(crate) fn new(file: FileId, base: usize, diags: &'d mut Vec<Diagnostic>) -> Builder<'d> {
        Builder {
            file,
            base,
            diags,
            depth: 0,
        }
    }

    /// The pair's byte range, without the trailing whitespace pest includes in rules that end
    /// with a repetition.
    pub(crate) fn span(&self, pair: &Pair<'_, Rule>) -> Span {
        let s = pair.as_span();
        let bytes = s.as_str().as_bytes();
        let mut len = bytes.len();
        while len > 0 && WHITESPACE.contains(&bytes[len - 1]) {
            len -= 1;
        }
        Span::new(
            self.file,
            self.base + s.start(),
            self.base + s.start() + len,
        )
    }

    pub(crate) fn ident(&mut self, pair: Pair<'_, Rule>) -> Ident {
        debug_assert_eq!(pair.as_rule(), Rule::ident);
        Ident {
            name: pair.as_str().to_owned(),
            span: self.span(&pair),
        }
    }

    pub(crate) fn string(&mut self, pair: Pair<'_, Rule>) -> StringLit {
        debug_assert_eq!(pair.as_rule(), Rule::string);
        let span = self.span(&pair);
        let body = pair.into_inner().next().map_or("", |b| b.as_str());
        StringLit {
            value: body.replace("\"\"", "\""),
            span,
        }
    }

    /// Enters a nested block; false (with an `E011` diagnostic) when nesting is too deep.
    fn enter_block(&mut self, span: Span) -> bool {
        if self.depth >= MAX_BLOCK_DEPTH {
            self.diags.push(
                Diagnostic::error(codes::NESTING_TOO_DEEP, span, "blocks nested too deeply")
                    .with_label(format!("more than {MAX_BLOCK_DEPTH} levels of nesting"))
                    .with_hint("split the model into smaller sub-models"),
            );
            return false;
        }
        self.depth += 1;
        true
    }

    // ------------------------------------------------------------ items

    /// Builds an `item` pair.
    pub(crate) fn item(&mut self, pair: Pair<'_, Rule>) -> Item {
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: item has one child");
        match inner.as_rule() {
            Rule::use_item => {
                let span = self.span(&inner);
                let mut it = inner.into_inner();
                it.next(); // USE
                let path = self.string(next(&mut it, "USE has a string"));
                Item::Use(Use { path, span })
            }
            Rule::type_block => Item::Types(self.type_block(inner)),
            Rule::port_type => {
                let span = self.span(&inner);
                let mut it = inner.into_inner();
                let name = self.port_type_header(next(&mut it, "PORT_TYPE has a header"));
                let members = it
                    .filter(|p| p.as_rule() == Rule::var_decl)
                    .map(|p| self.var_decl(p))
                    .collect();
                Item::PortType(PortType {
                    name,
                    members,
                    span,
                })
            }
            Rule::model => {
                let span = self.span(&inner);
                let mut it = inner.into_inner();
                let (name, extends) = self.model_header(next(&mut it, "MODEL has a header"));
                let sections = it
                    .filter(|p| p.as_rule() != Rule::kw_end)
                    .map(|p| self.model_section(p))
                    .collect();
                Item::Model(Model {
                    name,
                    extends,
                    sections,
                    span,
                })
            }
            Rule::process => {
                let span = self.span(&inner);
                let mut it = inner.into_inner();
                let name = self.process_header(next(&mut it, "PROCESS has a header"));
                let sections = it
                    .filter(|p| p.as_rule() != Rule::kw_end)
                    .map(|p| self.process_section(p))
                    .collect();
                Item::Process(Process {
                    name,
                    sections,
                    span,
                })
            }
            other => panic!("invariant: {other:?} is not an item"),
        }
    }

    pub(crate) fn type_block(&mut self, pair: Pair<'_, Rule>) -> TypeBlock {
        let span = self.span(&pair);
        let types = pair
            .into_inner()
            .filter(|p| p.as_rule() == Rule::type_def)
            .map(|p| self.type_def(p))
            .collect();
        TypeBlock { types, span }
    }

    pub(crate) fn type_def(&mut self, pair: Pair<'_, Rule>) -> TypeDef {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        let name = self.ident(next(&mut it, "a type has a name"));
        let default = self.expr(next(&mut it, "a type has a default"));
        let lower = self.expr(next(&mut it, "a type has a lower bound"));
        let upper = self.expr(next(&mut it, "a type has an upper bound"));
        let unit = it.next().map(|u| self.unit_attr(u));
        TypeDef {
            name,
            default,
            lower,
            upper,
            unit,
            span,
        }
    }

    fn unit_attr(&mut self, pair: Pair<'_, Rule>) -> StringLit {
        debug_assert_eq!(pair.as_rule(), Rule::unit_attr);
        let mut it = pair.into_inner();
        it.next(); // UNIT
        self.string(next(&mut it, "UNIT = has a string"))
    }

    pub(crate) fn port_type_header(&mut self, pair: Pair<'_, Rule>) -> Ident {
        let mut it = pair.into_inner();
        it.next(); // PORT_TYPE
        self.ident(next(&mut it, "PORT_TYPE has a name"))
    }

    pub(crate) fn model_header(&mut self, pair: Pair<'_, Rule>) -> (Ident, Option<Ident>) {
        let mut it = pair.into_inner();
        it.next(); // MODEL
        let name = self.ident(next(&mut it, "MODEL has a name"));
        let extends = it.nth(1).map(|base| self.ident(base));
        (name, extends)
    }

    pub(crate) fn process_header(&mut self, pair: Pair<'_, Rule>) -> Ident {
        let mut it = pair.into_inner();
        it.next(); // PROCESS
        self.ident(next(&mut it, "PROCESS has a name"))
    }

    // ------------------------------------------------------------ sections

    /// Builds a section whose first child is the keyword, then its items.
    fn section<T>(
        &mut self,
        pair: Pair<'_, Rule>,
        mut item: impl FnMut(&mut Self, Pair<'_, Rule>) -> T,
    ) -> Section<T> {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        let keyword_span = self.span(&next(&mut it, "a section starts with its keyword"));
        let items = it.map(|p| item(self, p)).collect();
        Section {
            items,
            keyword_span,
            span,
        }
    }

    pub(crate) fn model_section(&mut self, pair: Pair<'_, Rule>) -> ModelSection {
        match pair.as_rule() {
            Rule::parameter_section => {
                ModelSection::Parameter(self.section(pair, Self::param_decl))
            }
            Rule::variable_section => ModelSection::Variable(self.section(pair, Self::var_decl)),
            Rule::port_section => ModelSection::Port(self.section(pair, Self::port_decl)),
            Rule::unit_section => ModelSection::Unit(self.section(pair, Self::unit_decl)),
            Rule::set_section => ModelSection::Set(self.section(pair, Self::spec)),
            Rule::equation_section => ModelSection::Equation(self.section(pair, Self::equation)),
            Rule::topology_section => {
                ModelSection::Topology(self.section(pair, Self::topology_item))
            }
            Rule::selector_section => {
                ModelSection::Selector(self.section(pair, Self::selector_decl))
            }
            other => panic!("invariant: {other:?} is not a model section"),
        }
    }

    pub(crate) fn process_section(&mut self, pair: Pair<'_, Rule>) -> ProcessSection {
        match pair.as_rule() {
            Rule::unit_section => ProcessSection::Unit(self.section(pair, Self::unit_decl)),
            Rule::set_section => ProcessSection::Set(self.section(pair, Self::spec)),
            Rule::assign_section => ProcessSection::Assign(self.section(pair, Self::spec)),
            Rule::preset_section => ProcessSection::Preset(self.section(pair, Self::spec)),
            Rule::solution_section => {
                ProcessSection::SolutionParameters(self.section(pair, Self::spec))
            }
            Rule::initial_section => ProcessSection::Initial(self.initial(pair)),
            Rule::initialselector_section => {
                ProcessSection::InitialSelector(self.section(pair, Self::spec))
            }
            Rule::controller => ProcessSection::Controller(self.controller(pair)),
            Rule::schedule_section => {
                let span = self.span(&pair);
                let mut it = pair.into_inner();
                it.next(); // SCHEDULE
                let task = self.task(next(&mut it, "SCHEDULE has a task"));
                ProcessSection::Schedule(Schedule { task, span })
            }
            other => panic!("invariant: {other:?} is not a process section"),
        }
    }

    fn initial(&mut self, pair: Pair<'_, Rule>) -> Initial {
        let span = self.span(&pair);
        let mut it = pair.into_inner().peekable();
        let keyword_span = self.span(&next(&mut it, "INITIAL starts with its keyword"));
        let kind = if it.peek().is_some_and(|p| p.as_rule() == Rule::steady_state) {
            InitialKind::SteadyState
        } else {
            InitialKind::Equations(it.map(|p| self.equation(p)).collect())
        };
        Initial {
            kind,
            keyword_span,
            span,
        }
    }

    // ------------------------------------------------------------ declarations

    fn names(&mut self, pair: Pair<'_, Rule>) -> Vec<Ident> {
        debug_assert_eq!(pair.as_rule(), Rule::ident_list);
        pair.into_inner().map(|p| self.ident(p)).collect()
    }

    fn dims(&mut self, pair: Pair<'_, Rule>) -> Vec<Expr> {
        pair.into_inner()
            .filter(|p| p.as_rule() == Rule::expr)
            .map(|p| self.expr(p))
            .collect()
    }

    /// Splits the common `names AS [dims]` prefix of declarations.
    fn decl_head<'i>(
        &mut self,
        pair: Pair<'i, Rule>,
    ) -> (Vec<Ident>, Option<Vec<Expr>>, Vec<Pair<'i, Rule>>) {
        let mut it = pair.into_inner();
        let names = self.names(next(&mut it, "a declaration has names"));
        it.next(); // AS
        let mut rest: Vec<Pair<'i, Rule>> = it.filter(|p| p.as_rule() != Rule::semi).collect();
        let dims = if rest.first().is_some_and(|p| p.as_rule() == Rule::dims) {
            let d = rest.remove(0);
            self.refuse_product_array(&names);
            Some(self.dims(d))
        } else {
            None
        };
        (names, dims, rest)
    }

    /// `E005` for an array named `PRODUCT` (any letter case): `Product(i)` in an expression is
    /// the reduction (keywords.rs), so such an array could not be indexed.
    fn refuse_product_array(&mut self, names: &[Ident]) {
        for n in names
            .iter()
            .filter(|n| n.name.eq_ignore_ascii_case("PRODUCT"))
        {
            self.diags.push(
                Diagnostic::error(
                    codes::RESERVED_KEYWORD,
                    n.span,
                    format!("an array cannot be named `{}`", n.name),
                )
                .with_label(format!(
                    "`{}(…)` in an expression is the PRODUCT reduction",
                    n.name
                ))
                .with_hint(format!(
                    "rename the array, e.g. `{}s`; a scalar (a unit, port or variable) may be named `{}`",
                    n.name, n.name
                )),
            );
        }
    }

    pub(crate) fn param_decl(&mut self, pair: Pair<'_, Rule>) -> ParamDecl {
        let span = self.span(&pair);
        let (names, dims, rest) = self.decl_head(pair);
        let mut rest = rest.into_iter();
        let kind_pair = rest.next().expect("invariant: a parameter has a kind");
        let kind = match kind_pair.as_str().to_ascii_uppercase().as_str() {
            "REAL" => ParamKind::Real,
            "INTEGER" => ParamKind::Integer,
            _ => ParamKind::Logical,
        };
        let attrs = rest.map(|p| self.attr(p)).collect();
        ParamDecl {
            names,
            dims,
            kind,
            attrs,
            span,
        }
    }

    pub(crate) fn var_decl(&mut self, pair: Pair<'_, Rule>) -> VarDecl {
        let span = self.span(&pair);
        let (names, dims, rest) = self.decl_head(pair);
        let mut rest = rest.into_iter();
        let type_name = self.ident(rest.next().expect("invariant: a variable has a type"));
        let attrs = rest.map(|p| self.attr(p)).collect();
        VarDecl {
            names,
            dims,
            type_name,
            attrs,
            span,
        }
    }

    pub(crate) fn port_decl(&mut self, pair: Pair<'_, Rule>) -> PortDecl {
        let span = self.span(&pair);
        let (names, dims, rest) = self.decl_head(pair);
        let mut rest = rest.into_iter();
        let dir = rest.next().expect("invariant: a port has a direction");
        let direction = if dir.as_str().eq_ignore_ascii_case("INLET") {
            PortDirection::Inlet
        } else {
            PortDirection::Outlet
        };
        let port_type = self.ident(rest.next().expect("invariant: a port has a type"));
        PortDecl {
            names,
            dims,
            direction,
            port_type,
            span,
        }
    }

    /// Builds a `selector_decl` pair: `names AS (states) [DEFAULT state]`.
    pub(crate) fn selector_decl(&mut self, pair: Pair<'_, Rule>) -> SelectorDecl {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        let names = self.names(next(&mut it, "a selector declaration has names"));
        it.next(); // AS
        let states = self.names(next(&mut it, "a selector declaration has states"));
        let default = it
            .find(|p| p.as_rule() == Rule::ident)
            .map(|p| self.ident(p));
        SelectorDecl {
            names,
            states,
            default,
            span,
        }
    }

    /// Builds a `when_branch` pair (inside a block already entered by its CASE).
    fn when_branch(&mut self, pair: Pair<'_, Rule>) -> WhenBranch {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        it.next(); // WHEN
        let state = self.ident(next(&mut it, "WHEN has a state"));
        let mut equations = Vec::new();
        let mut switches = Vec::new();
        for p in it {
            match p.as_rule() {
                Rule::equation => equations.push(self.equation(p)),
                Rule::switch_to => {
                    let span = self.span(&p);
                    let mut s = p.into_inner();
                    s.next(); // SWITCH
                    s.next(); // TO
                    let to = self.ident(next(&mut s, "SWITCH TO has a state"));
                    s.next(); // IF
                    let condition = self.expr(next(&mut s, "SWITCH TO has a condition"));
                    switches.push(SwitchTo {
                        to,
                        condition,
                        span,
                    });
                }
                _ => {}
            }
        }
        WhenBranch {
            state,
            equations,
            switches,
            span,
        }
    }

    pub(crate) fn unit_decl(&mut self, pair: Pair<'_, Rule>) -> UnitDecl {
        let span = self.span(&pair);
        let (names, dims, rest) = self.decl_head(pair);
        let model = self.ident(
            rest.into_iter()
                .next()
                .expect("invariant: a unit has a model"),
        );
        UnitDecl {
            names,
            dims,
            model,
            span,
        }
    }

    fn attr(&mut self, pair: Pair<'_, Rule>) -> Attr {
        let span = self.span(&pair);
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: attr has one child");
        let kind = match inner.as_rule() {
            Rule::unit_attr => AttrKind::Unit(self.unit_attr(inner)),
            rule => {
                let value = self.expr(inner.into_inner().nth(1).expect("invariant: attr value"));
                match rule {
                    Rule::default_attr => AttrKind::Default(value),
                    Rule::lower_attr => AttrKind::Lower(value),
                    Rule::upper_attr => AttrKind::Upper(value),
                    other => panic!("invariant: {other:?} is not an attribute"),
                }
            }
        };
        Attr { kind, span }
    }

    // ------------------------------------------------------------ statements

    /// Builds a `spec` pair.
    pub(crate) fn spec(&mut self, pair: Pair<'_, Rule>) -> Spec {
        let span = self.span(&pair);
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: spec has one child");
        let kind = match inner.as_rule() {
            Rule::assign_spec => {
                let mut it = inner.into_inner();
                let target = self.path(next(&mut it, "a spec has a target"));
                let value = self.expr(next(&mut it, "a spec has a value"));
                SpecKind::Assign { target, value }
            }
            Rule::within_spec => {
                let mut it = inner.into_inner();
                it.next(); // WITHIN
                let scope = self.path(next(&mut it, "WITHIN has a path"));
                let body = self.block(span, it, Rule::spec, Self::spec);
                SpecKind::Within { scope, body }
            }
            other => panic!("invariant: {other:?} is not a spec"),
        };
        Spec { kind, span }
    }

    /// Builds the items of `rule` among `pairs` as a nested block (depth-limited).
    fn block<'i, T>(
        &mut self,
        span: Span,
        pairs: impl Iterator<Item = Pair<'i, Rule>>,
        rule: Rule,
        mut item: impl FnMut(&mut Self, Pair<'_, Rule>) -> T,
    ) -> Vec<T> {
        if !self.enter_block(span) {
            return Vec::new();
        }
        let items = pairs
            .filter(|p| p.as_rule() == rule)
            .map(|p| item(self, p))
            .collect();
        self.depth -= 1;
        items
    }

    /// Builds an `equation` pair.
    pub(crate) fn equation(&mut self, pair: Pair<'_, Rule>) -> Equation {
        let span = self.span(&pair);
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: equation has one child");
        let kind = match inner.as_rule() {
            Rule::simple_eqn => {
                let mut it = inner.into_inner();
                let lhs = self.expr(next(&mut it, "an equation has a left side"));
                let rhs = self.expr(next(&mut it, "an equation has a right side"));
                EquationKind::Simple { lhs, rhs }
            }
            Rule::for_eqn => {
                let mut it = inner.into_inner().peekable();
                it.next(); // FOR
                let index = self.ident(next(&mut it, "FOR has an index"));
                let from = self.expr(next(&mut it, "FOR has a start"));
                it.next(); // TO
                let to = self.expr(next(&mut it, "FOR has an end"));
                let step = if it.peek().is_some_and(|p| p.as_rule() == Rule::kw_step) {
                    it.next();
                    Some(self.expr(next(&mut it, "STEP has a value")))
                } else {
                    None
                };
                let body = self.block(span, it, Rule::equation, Self::equation);
                EquationKind::For {
                    index,
                    from,
                    to,
                    step,
                    body,
                }
            }
            Rule::if_eqn => {
                let mut it = inner.into_inner();
                it.next(); // IF
                let condition = self.expr(next(&mut it, "IF has a condition"));
                it.next(); // THEN
                let then_pair = next(&mut it, "IF has a THEN body");
                let then_body =
                    self.block(span, then_pair.into_inner(), Rule::equation, Self::equation);
                let else_body = it
                    .find(|p| p.as_rule() == Rule::else_body)
                    .map(|p| self.block(span, p.into_inner(), Rule::equation, Self::equation));
                EquationKind::If {
                    condition,
                    then_body,
                    else_body,
                }
            }
            Rule::within_eqn => {
                let mut it = inner.into_inner();
                it.next(); // WITHIN
                let scope = self.path(next(&mut it, "WITHIN has a path"));
                let body = self.block(span, it, Rule::equation, Self::equation);
                EquationKind::Within { scope, body }
            }
            Rule::case_eqn => {
                let mut it = inner.into_inner();
                it.next(); // CASE
                let selector = self.path(next(&mut it, "CASE has a selector"));
                it.next(); // OF
                let branches = self.block(span, it, Rule::when_branch, Self::when_branch);
                EquationKind::Case { selector, branches }
            }
            other => panic!("invariant: {other:?} is not an equation"),
        };
        Equation { kind, span }
    }

    /// Builds a `topology_item` pair.
    pub(crate) fn topology_item(&mut self, pair: Pair<'_, Rule>) -> TopologyItem {
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: topology item has one child");
        match inner.as_rule() {
            Rule::connection => TopologyItem::Connection(self.connection(inner)),
            Rule::connection_loop => TopologyItem::For(self.connection_loop(inner)),
            other => panic!("invariant: {other:?} is not a topology item"),
        }
    }

    fn connection(&mut self, pair: Pair<'_, Rule>) -> Connection {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        let from = self.path(next(&mut it, "a connection has a source"));
        let to = self.path(next(&mut it, "a connection has a target"));
        Connection { from, to, span }
    }

    fn connection_loop(&mut self, pair: Pair<'_, Rule>) -> ConnectionLoop {
        let span = self.span(&pair);
        let mut it = pair.into_inner().peekable();
        it.next(); // FOR
        let index = self.ident(next(&mut it, "FOR has an index"));
        let from = self.expr(next(&mut it, "FOR has a start"));
        it.next(); // TO
        let to = self.expr(next(&mut it, "FOR has an end"));
        let step = if it.peek().is_some_and(|p| p.as_rule() == Rule::kw_step) {
            it.next();
            Some(self.expr(next(&mut it, "STEP has a value")))
        } else {
            None
        };
        let body = self.block(span, it, Rule::topology_item, Self::topology_item);
        ConnectionLoop {
            index,
            from,
            to,
            step,
            body,
            span,
        }
    }

    // ------------------------------------------------------------ controller

    pub(crate) fn controller(&mut self, pair: Pair<'_, Rule>) -> Controller {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        let name = self.controller_header(next(&mut it, "CONTROLLER has a header"));
        let items = it
            .filter(|p| p.as_rule() == Rule::controller_item)
            .map(|p| self.controller_item(p))
            .collect();
        Controller { name, items, span }
    }

    pub(crate) fn controller_header(&mut self, pair: Pair<'_, Rule>) -> Ident {
        let mut it = pair.into_inner();
        it.next(); // CONTROLLER
        self.ident(next(&mut it, "CONTROLLER has a name"))
    }

    pub(crate) fn controller_item(&mut self, pair: Pair<'_, Rule>) -> ControllerItem {
        let span = self.span(&pair);
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: controller item has one child");
        let rule = inner.as_rule();
        let mut it = inner.into_inner();
        let keyword = next(&mut it, "a controller item starts with a keyword");
        let kind = match rule {
            Rule::sample_item => ControllerItemKind::Sample(self.expr(next(&mut it, "a value"))),
            Rule::prediction_item => {
                ControllerItemKind::Prediction(self.expr(next(&mut it, "a value")))
            }
            Rule::control_item => ControllerItemKind::Control(self.expr(next(&mut it, "a value"))),
            Rule::options_item => ControllerItemKind::Options(it.map(|p| self.spec(p)).collect()),
            Rule::variable_item => {
                let role = match keyword.as_str().to_ascii_uppercase().as_str() {
                    "MANIPULATED" => ControllerRole::Manipulated,
                    "CONTROLLED" => ControllerRole::Controlled,
                    _ => ControllerRole::Disturbance,
                };
                let variable = self.path(next(&mut it, "a controller variable"));
                let attrs = it
                    .filter(|p| p.as_rule() == Rule::control_attr)
                    .map(|p| self.control_attr(p))
                    .collect();
                ControllerItemKind::Variable {
                    role,
                    variable,
                    attrs,
                }
            }
            other => panic!("invariant: {other:?} is not a controller item"),
        };
        ControllerItem { kind, span }
    }

    fn control_attr(&mut self, pair: Pair<'_, Rule>) -> ControlAttr {
        let span = self.span(&pair);
        let mut it = pair.into_inner();
        let first = next(&mut it, "a controller attribute");
        let kind = if first.as_rule() == Rule::target_attr {
            let mut t = first.into_inner();
            t.next(); // TARGET
            let name = self.ident(next(&mut t, "TARGET has a name"));
            let value = self.expr(next(&mut t, "TARGET has a value"));
            ControlAttrKind::Target { name, value }
        } else {
            let value = self.expr(next(&mut it, "a controller attribute value"));
            match first.as_str().to_ascii_uppercase().as_str() {
                "LOWER" => ControlAttrKind::Lower(value),
                "UPPER" => ControlAttrKind::Upper(value),
                "RATE" => ControlAttrKind::Rate(value),
                "MOVE_WEIGHT" => ControlAttrKind::MoveWeight(value),
                "WEIGHT" => ControlAttrKind::Weight(value),
                _ => ControlAttrKind::Soft(value),
            }
        };
        ControlAttr { kind, span }
    }

    // ------------------------------------------------------------ schedule

    /// Builds a `task` pair.
    pub(crate) fn task(&mut self, pair: Pair<'_, Rule>) -> Task {
        let span = self.span(&pair);
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: task has one child");
        let rule = inner.as_rule();
        let mut it = inner.into_inner();
        it.next(); // the task keyword
        let kind = match rule {
            Rule::sequence_task => TaskKind::Sequence(self.block(span, it, Rule::task, Self::task)),
            Rule::continue_for => {
                it.next(); // FOR
                TaskKind::ContinueFor(self.expr(next(&mut it, "CONTINUE FOR has a duration")))
            }
            Rule::continue_until => {
                it.next(); // UNTIL
                TaskKind::ContinueUntil(self.expr(next(&mut it, "CONTINUE UNTIL has a condition")))
            }
            Rule::reset_task => TaskKind::Reset(self.block(span, it, Rule::spec, Self::spec)),
            Rule::linearise_task => {
                let name = self.ident(next(&mut it, "LINEARISE has a name"));
                let items = it
                    .filter(|p| p.as_rule() == Rule::lin_item)
                    .map(|p| self.lin_item(p))
                    .collect();
                TaskKind::Linearise(Linearise { name, items })
            }
            Rule::activate_task => TaskKind::Activate(self.ident(next(&mut it, "a controller"))),
            Rule::deactivate_task => {
                TaskKind::Deactivate(self.ident(next(&mut it, "a controller")))
            }
            Rule::message_task => TaskKind::Message(self.string(next(&mut it, "a message"))),
            Rule::stop_task => TaskKind::Stop,
            other => panic!("invariant: {other:?} is not a task"),
        };
        Task { kind, span }
    }

    fn lin_item(&mut self, pair: Pair<'_, Rule>) -> LinItem {
        let span = self.span(&pair);
        let inner = pair
            .into_inner()
            .next()
            .expect("invariant: lin item has one child");
        let rule = inner.as_rule();
        let mut it = inner.into_inner();
        it.next(); // keyword
        let value = next(&mut it, "a LINEARISE item value");
        let kind = match rule {
            Rule::lin_file => LinItemKind::File(self.string(value)),
            Rule::lin_inputs => {
                LinItemKind::Inputs(value.into_inner().map(|p| self.path(p)).collect())
            }
            _ => LinItemKind::Outputs(value.into_inner().map(|p| self.path(p)).collect()),
        };
        LinItem { kind, span }
    }
}
