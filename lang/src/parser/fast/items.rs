//! Items, sections and statements of the direct parser, one function per grammar rule (the
//! rule is quoted above each function). Each builds the node `Builder` builds from that rule's
//! pair; see the module docs of [`super`] for the position and choice rules.

use super::Parser;
use super::words::Word;
use crate::ast::*;

impl Parser<'_> {
    pub(super) fn starts_item(&self, at: usize) -> bool {
        matches!(
            self.word_at(at),
            Some((
                Word::Use | Word::Type | Word::PortType | Word::Model | Word::Process,
                _
            ))
        )
    }

    /// `item = { use_item | type_block | port_type | model | process }`
    pub(super) fn item(&mut self) -> Option<Item> {
        let start = self.pos;
        let word = self.word()?;
        match word {
            // use_item = { kw_use ~ string ~ semi }
            Word::Use => {
                self.eat(Word::Use)?;
                self.skip();
                let path = self.string()?;
                self.skip();
                self.punct(b";")?;
                Some(Item::Use(Use {
                    path,
                    span: self.span_from(start),
                }))
            }
            // type_block = { kw_type ~ type_def* ~ kw_end }
            Word::Type => {
                self.eat(Word::Type)?;
                self.skip();
                let types = self.rep(Self::starts_name, Self::type_def)?;
                self.skip();
                self.eat(Word::End)?;
                Some(Item::Types(TypeBlock {
                    types,
                    span: self.span_from(start),
                }))
            }
            // port_type = { port_type_header ~ var_decl* ~ kw_end }
            // port_type_header = { kw_port_type ~ ident }
            Word::PortType => {
                self.eat(Word::PortType)?;
                self.skip();
                let name = self.ident()?;
                self.skip();
                let members = self.rep(Self::starts_name, Self::var_decl)?;
                self.skip();
                self.eat(Word::End)?;
                Some(Item::PortType(PortType {
                    name,
                    members,
                    span: self.span_from(start),
                }))
            }
            Word::Model => self.model(start).map(Item::Model),
            Word::Process => self.process(start).map(Item::Process),
            _ => None,
        }
    }

    /// `type_def = { ident ~ '=' ~ expr ~ ':' ~ expr ~ ':' ~ expr ~ unit_attr? }`
    pub(super) fn type_def(&mut self) -> Option<TypeDef> {
        let start = self.pos;
        let name = self.ident()?;
        self.skip();
        self.punct(b"=")?;
        self.skip();
        let default = self.expr()?;
        self.skip();
        self.punct(b":")?;
        self.skip();
        let lower = self.expr()?;
        self.skip();
        self.punct(b":")?;
        self.skip();
        let upper = self.expr()?;
        self.skip();
        let unit = if self.starts_unit_attr(self.pos) {
            Some(self.unit_attr()?)
        } else {
            None
        };
        Some(TypeDef {
            name,
            default,
            lower,
            upper,
            unit,
            span: self.span_from(start),
        })
    }

    /// `UNIT` followed by `=`: the start of a `unit_attr` (a `UNIT` without `=` is a section).
    pub(super) fn starts_unit_attr(&self, at: usize) -> bool {
        match self.word_at(at) {
            Some((Word::Unit, end)) => self.byte(self.trivia_end(end)) == b'=',
            _ => false,
        }
    }

    /// `unit_attr = { kw_unit ~ '=' ~ string }`
    pub(super) fn unit_attr(&mut self) -> Option<StringLit> {
        self.eat(Word::Unit)?;
        self.skip();
        self.punct(b"=")?;
        self.skip();
        self.string()
    }

    // ------------------------------------------------------------ models

    /// `model = { model_header ~ model_section* ~ kw_end }`
    /// `model_header = { kw_model ~ ident ~ (kw_extends ~ ident)? }`
    pub(super) fn model(&mut self, start: usize) -> Option<Model> {
        self.eat(Word::Model)?;
        self.skip();
        let name = self.ident()?;
        self.skip();
        let extends = if self.word() == Some(Word::Extends) {
            self.eat(Word::Extends)?;
            self.skip();
            Some(self.ident()?)
        } else {
            None
        };
        self.skip();
        let mut sections = Vec::new();
        loop {
            let next = self.next_token();
            let Some((word, _)) = self.word_at(next) else {
                break;
            };
            self.pos = next;
            let section = match word {
                Word::Parameter => {
                    ModelSection::Parameter(self.section(Self::starts_name, Self::param_decl)?)
                }
                Word::Variable => {
                    ModelSection::Variable(self.section(Self::starts_name, Self::var_decl)?)
                }
                Word::Port => ModelSection::Port(self.section(Self::starts_name, Self::port_decl)?),
                Word::Unit => ModelSection::Unit(self.unit_section()?),
                Word::Set => ModelSection::Set(self.section(Self::starts_spec, Self::spec)?),
                Word::Equation => {
                    ModelSection::Equation(self.section(Self::starts_equation, Self::equation)?)
                }
                Word::Topology => ModelSection::Topology(
                    self.section(Self::starts_topology, Self::topology_item)?,
                ),
                Word::Selector => {
                    ModelSection::Selector(self.section(Self::starts_name, Self::selector_decl)?)
                }
                _ => break,
            };
            sections.push(section);
        }
        // The loop may have stopped at the next token without consuming the trivia before it.
        self.skip();
        self.eat(Word::End)?;
        Some(Model {
            name,
            extends,
            sections,
            span: self.span_from(start),
        })
    }

    /// A section: its keyword (at the current position), then `item*`.
    pub(super) fn section<T>(
        &mut self,
        starts: fn(&Self, usize) -> bool,
        item: fn(&mut Self) -> Option<T>,
    ) -> Option<Section<T>> {
        let start = self.pos;
        let (_, keyword_end) = self.word_at(start)?;
        self.pos = keyword_end;
        self.skip();
        let items = self.rep(starts, item)?;
        Some(Section {
            items,
            keyword_span: self.span(start, keyword_end),
            span: self.span_from(start),
        })
    }

    /// `unit_section = { kw_unit ~ !'=' ~ unit_decl* }`
    pub(super) fn unit_section(&mut self) -> Option<Section<UnitDecl>> {
        let start = self.pos;
        self.eat(Word::Unit)?;
        let keyword_end = self.pos;
        self.skip();
        if self.byte(self.pos) == b'=' {
            return None;
        }
        self.skip();
        let items = self.rep(Self::starts_name, Self::unit_decl)?;
        Some(Section {
            items,
            keyword_span: self.span(start, keyword_end),
            span: self.span_from(start),
        })
    }

    // ------------------------------------------------------------ declarations

    /// `ident_list ~ kw_as ~ dims?`, then the `~` after it.
    pub(super) fn decl_head(&mut self) -> Option<(Vec<Ident>, Option<Vec<Expr>>)> {
        // ident_list = { ident ~ (',' ~ ident)* }
        let first = self.ident()?;
        let names = self.comma_list(first, Self::ident)?;
        self.skip();
        self.eat(Word::As)?;
        self.skip();
        let dims = if self.word() == Some(Word::Array) {
            // An array named `PRODUCT` is the builder's `E005` (its elements would read as the
            // reduction): the pest path reports it.
            if names.iter().any(|n| n.name.eq_ignore_ascii_case("PRODUCT")) {
                return None;
            }
            let dims = self.dims()?;
            self.skip();
            Some(dims)
        } else {
            None
        };
        Some((names, dims))
    }

    /// `dims = { kw_array ~ '(' ~ expr ~ (',' ~ expr)* ~ ')' ~ kw_of }`
    pub(super) fn dims(&mut self) -> Option<Vec<Expr>> {
        self.eat(Word::Array)?;
        self.skip();
        self.punct(b"(")?;
        self.skip();
        let first = self.expr()?;
        let dims = self.comma_list(first, Self::expr)?;
        self.skip();
        self.punct(b")")?;
        self.skip();
        self.eat(Word::Of)?;
        Some(dims)
    }

    /// `attr* ~ semi?` ending a declaration, after its `~`.
    pub(super) fn attrs_and_semi(&mut self) -> Option<Vec<Attr>> {
        let attrs = self.rep(Self::starts_attr, Self::attr)?;
        self.skip();
        let _ = self.punct(b";");
        Some(attrs)
    }

    /// `param_decl = { ident_list ~ kw_as ~ dims? ~ param_kind ~ attr* ~ semi? }`
    pub(super) fn param_decl(&mut self) -> Option<ParamDecl> {
        let start = self.pos;
        let (names, dims) = self.decl_head()?;
        let kind = match self.word()? {
            Word::Real => ParamKind::Real,
            Word::Integer => ParamKind::Integer,
            Word::Logical => ParamKind::Logical,
            _ => return None,
        };
        self.pos = self.word_at(self.pos)?.1;
        self.skip();
        let attrs = self.attrs_and_semi()?;
        Some(ParamDecl {
            names,
            dims,
            kind,
            attrs,
            span: self.span_from(start),
        })
    }

    /// `var_decl = { ident_list ~ kw_as ~ dims? ~ ident ~ attr* ~ semi? }`
    pub(super) fn var_decl(&mut self) -> Option<VarDecl> {
        let start = self.pos;
        let (names, dims) = self.decl_head()?;
        let type_name = self.ident()?;
        self.skip();
        let attrs = self.attrs_and_semi()?;
        Some(VarDecl {
            names,
            dims,
            type_name,
            attrs,
            span: self.span_from(start),
        })
    }

    /// `port_decl = { ident_list ~ kw_as ~ dims? ~ port_direction ~ ident ~ semi? }`
    pub(super) fn port_decl(&mut self) -> Option<PortDecl> {
        let start = self.pos;
        let (names, dims) = self.decl_head()?;
        let direction = match self.word()? {
            Word::Inlet => PortDirection::Inlet,
            Word::Outlet => PortDirection::Outlet,
            _ => return None,
        };
        self.pos = self.word_at(self.pos)?.1;
        self.skip();
        let port_type = self.ident()?;
        self.skip();
        let _ = self.punct(b";");
        Some(PortDecl {
            names,
            dims,
            direction,
            port_type,
            span: self.span_from(start),
        })
    }

    /// `unit_decl = { ident_list ~ kw_as ~ dims? ~ ident ~ semi? }`
    pub(super) fn unit_decl(&mut self) -> Option<UnitDecl> {
        let start = self.pos;
        let (names, dims) = self.decl_head()?;
        let model = self.ident()?;
        self.skip();
        let _ = self.punct(b";");
        Some(UnitDecl {
            names,
            dims,
            model,
            span: self.span_from(start),
        })
    }

    /// `DEFAULT`, `LOWER` or `UPPER` followed by an expression, or `UNIT =`. Without an
    /// expression after it the word is the name of the next declaration (`Lower AS Len`, `Lower,
    /// Upper AS Len`: pest's `attr` fails there and it backtracks to the next `ident_list`).
    pub(super) fn starts_attr(&self, at: usize) -> bool {
        match self.word_at(at) {
            Some((Word::Default | Word::Lower | Word::Upper, end)) => {
                self.starts_expr(self.trivia_end(end))
            }
            _ => self.starts_unit_attr(at),
        }
    }

    /// `attr = { default_attr | lower_attr | upper_attr | unit_attr }`, each
    /// `kw_default ~ expr` (…) or `unit_attr`.
    pub(super) fn attr(&mut self) -> Option<Attr> {
        let start = self.pos;
        let kind = match self.word()? {
            Word::Unit => AttrKind::Unit(self.unit_attr()?),
            word => {
                self.eat(word)?;
                self.skip();
                let value = self.expr()?;
                match word {
                    Word::Default => AttrKind::Default(value),
                    Word::Lower => AttrKind::Lower(value),
                    Word::Upper => AttrKind::Upper(value),
                    _ => return None,
                }
            }
        };
        Some(Attr {
            kind,
            span: self.span_from(start),
        })
    }

    // ------------------------------------------------------------ statements

    /// `spec` can start at `at`. `SAMPLE` and `CONTROL` are names here only as a path followed
    /// by `:=` (in a controller's `OPTIONS` they may also start the next item, where pest's
    /// `assign_spec` fails and it backtracks).
    pub(super) fn starts_spec(&self, at: usize) -> bool {
        match self.word_at(at) {
            Some((Word::Sample | Word::Control, _)) => self.path_then_assign(at),
            Some((w, _)) => w.is_name() || w == Word::Within,
            None => false,
        }
    }

    /// A path at `at` followed by `:=` (a lookahead: the position does not move).
    fn path_then_assign(&self, at: usize) -> bool {
        let mut probe = Parser { pos: at, ..*self };
        probe.path().is_some() && probe.bytes[probe.next_token()..].starts_with(b":=")
    }

    /// `spec = { assign_spec | within_spec }`
    pub(super) fn spec(&mut self) -> Option<Spec> {
        let start = self.pos;
        let kind = if self.word()? == Word::Within {
            // within_spec = { kw_within ~ path ~ kw_do ~ spec* ~ kw_end }
            self.eat(Word::Within)?;
            self.skip();
            let scope = self.path()?;
            self.skip();
            self.eat(Word::Do)?;
            self.skip();
            let body = self.block(Self::starts_spec, Self::spec)?;
            self.skip();
            self.eat(Word::End)?;
            SpecKind::Within { scope, body }
        } else {
            // assign_spec = { path ~ ":=" ~ expr ~ semi }
            let target = self.path()?;
            self.skip();
            self.punct(b":=")?;
            self.skip();
            let value = self.expr()?;
            self.skip();
            self.punct(b";")?;
            SpecKind::Assign { target, value }
        };
        Some(Spec {
            kind,
            span: self.span_from(start),
        })
    }

    pub(super) fn starts_equation(&self, at: usize) -> bool {
        matches!(
            self.word_at(at),
            Some((Word::For | Word::If | Word::Case | Word::Within, _))
        ) || self.starts_expr(at)
    }

    /// `selector_decl = { ident_list ~ kw_as ~ '(' ~ ident_list ~ ')' ~ (kw_default ~ ident)?
    /// ~ semi? }`
    pub(super) fn selector_decl(&mut self) -> Option<SelectorDecl> {
        let start = self.pos;
        let first = self.ident()?;
        let names = self.comma_list(first, Self::ident)?;
        self.skip();
        self.eat(Word::As)?;
        self.skip();
        self.punct(b"(")?;
        self.skip();
        let first = self.ident()?;
        let states = self.comma_list(first, Self::ident)?;
        self.skip();
        self.punct(b")")?;
        self.skip();
        let default = if self.word() == Some(Word::Default) {
            self.eat(Word::Default)?;
            self.skip();
            Some(self.ident()?)
        } else {
            None
        };
        self.skip();
        let _ = self.punct(b";");
        Some(SelectorDecl {
            names,
            states,
            default,
            span: self.span_from(start),
        })
    }

    /// `case_eqn = { kw_case ~ path ~ kw_of ~ when_branch+ ~ kw_end }`
    fn case_eqn(&mut self) -> Option<EquationKind> {
        self.eat(Word::Case)?;
        self.skip();
        let selector = self.path()?;
        self.skip();
        self.eat(Word::Of)?;
        self.skip();
        let branches = self.block(
            |p, at| matches!(p.word_at(at), Some((Word::When, _))),
            Self::when_branch,
        )?;
        if branches.is_empty() {
            return None;
        }
        self.skip();
        self.eat(Word::End)?;
        Some(EquationKind::Case { selector, branches })
    }

    /// `when_branch = { kw_when ~ ident ~ ':' ~ (switch_to | equation)* }`,
    /// `switch_to = { kw_switch ~ kw_to ~ ident ~ kw_if ~ cond ~ semi }`
    fn when_branch(&mut self) -> Option<WhenBranch> {
        let start = self.pos;
        self.eat(Word::When)?;
        self.skip();
        let state = self.ident()?;
        self.skip();
        self.punct(b":")?;
        self.skip();
        let mut equations = Vec::new();
        let mut switches = Vec::new();
        let starts = |p: &Self, at: usize| {
            matches!(p.word_at(at), Some((Word::Switch, _))) || p.starts_equation(at)
        };
        self.rep(starts, |p| {
            if p.word() == Some(Word::Switch) {
                let at = p.pos;
                p.eat(Word::Switch)?;
                p.skip();
                p.eat(Word::To)?;
                p.skip();
                let to = p.ident()?;
                p.skip();
                p.eat(Word::If)?;
                p.skip();
                let condition = p.cond()?;
                p.skip();
                p.punct(b";")?;
                switches.push(SwitchTo {
                    to,
                    condition,
                    span: p.span_from(at),
                });
            } else {
                equations.push(p.equation()?);
            }
            Some(())
        })?;
        Some(WhenBranch {
            state,
            equations,
            switches,
            span: self.span_from(start),
        })
    }

    /// `equation = { simple_eqn | for_eqn | if_eqn | within_eqn }` (`simple_eqn` cannot start
    /// with `FOR`, `IF` or `WITHIN`: they are reserved).
    pub(super) fn equation(&mut self) -> Option<Equation> {
        let start = self.pos;
        let kind = match self.word() {
            Some(Word::For) => self.for_eqn()?,
            Some(Word::If) => self.if_eqn()?,
            Some(Word::Case) => self.case_eqn()?,
            Some(Word::Within) => {
                // within_eqn = { kw_within ~ path ~ kw_do ~ equation* ~ kw_end }
                self.eat(Word::Within)?;
                self.skip();
                let scope = self.path()?;
                self.skip();
                self.eat(Word::Do)?;
                self.skip();
                let body = self.block(Self::starts_equation, Self::equation)?;
                self.skip();
                self.eat(Word::End)?;
                EquationKind::Within { scope, body }
            }
            _ => {
                // simple_eqn = { expr ~ '=' ~ expr ~ semi }
                let lhs = self.expr()?;
                self.skip();
                self.punct(b"=")?;
                self.skip();
                let rhs = self.expr()?;
                self.skip();
                self.punct(b";")?;
                EquationKind::Simple { lhs, rhs }
            }
        };
        Some(Equation {
            kind,
            span: self.span_from(start),
        })
    }

    /// `for_eqn = { kw_for ~ ident ~ ":=" ~ expr ~ kw_to ~ expr ~ (kw_step ~ expr)? ~ kw_do ~
    /// equation* ~ kw_end }`
    pub(super) fn for_eqn(&mut self) -> Option<EquationKind> {
        let (index, from, to, step) = self.for_head()?;
        let body = self.block(Self::starts_equation, Self::equation)?;
        self.skip();
        self.eat(Word::End)?;
        Some(EquationKind::For {
            index,
            from,
            to,
            step,
            body,
        })
    }

    /// `kw_for ~ ident ~ ":=" ~ expr ~ kw_to ~ expr ~ (kw_step ~ expr)? ~ kw_do`, then the `~`
    /// before the body (shared by `for_eqn` and `connection_loop`).
    pub(super) fn for_head(&mut self) -> Option<(Ident, Expr, Expr, Option<Expr>)> {
        self.eat(Word::For)?;
        self.skip();
        let index = self.ident()?;
        self.skip();
        self.punct(b":=")?;
        self.skip();
        let from = self.expr()?;
        self.skip();
        self.eat(Word::To)?;
        self.skip();
        let to = self.expr()?;
        self.skip();
        let step = if self.word() == Some(Word::Step) {
            self.eat(Word::Step)?;
            self.skip();
            Some(self.expr()?)
        } else {
            None
        };
        self.skip();
        self.eat(Word::Do)?;
        self.skip();
        Some((index, from, to, step))
    }

    /// `if_eqn = { kw_if ~ cond ~ kw_then ~ then_body ~ (kw_else ~ else_body)? ~ kw_end }`,
    /// `then_body = { equation* }`, `else_body = { equation* }`
    pub(super) fn if_eqn(&mut self) -> Option<EquationKind> {
        self.eat(Word::If)?;
        self.skip();
        let condition = self.cond()?;
        self.skip();
        self.eat(Word::Then)?;
        self.skip();
        let then_body = self.block(Self::starts_equation, Self::equation)?;
        self.skip();
        let else_body = if self.word() == Some(Word::Else) {
            self.eat(Word::Else)?;
            self.skip();
            Some(self.block(Self::starts_equation, Self::equation)?)
        } else {
            None
        };
        self.skip();
        self.eat(Word::End)?;
        Some(EquationKind::If {
            condition,
            then_body,
            else_body,
        })
    }

    pub(super) fn starts_topology(&self, at: usize) -> bool {
        self.word_at(at)
            .is_some_and(|(w, _)| w.is_name() || w == Word::For)
    }

    /// `topology_item = { connection | connection_loop }` (`path` cannot start with `FOR`).
    pub(super) fn topology_item(&mut self) -> Option<TopologyItem> {
        if self.word() == Some(Word::For) {
            self.connection_loop().map(TopologyItem::For)
        } else {
            self.connection().map(TopologyItem::Connection)
        }
    }

    /// `connection_loop = { kw_for ~ ident ~ ":=" ~ expr ~ kw_to ~ expr ~ (kw_step ~ expr)? ~
    /// kw_do ~ topology_item* ~ kw_end }`
    pub(super) fn connection_loop(&mut self) -> Option<ConnectionLoop> {
        let start = self.pos;
        let (index, from, to, step) = self.for_head()?;
        let body = self.block(Self::starts_topology, Self::topology_item)?;
        self.skip();
        self.eat(Word::End)?;
        Some(ConnectionLoop {
            index,
            from,
            to,
            step,
            body,
            span: self.span_from(start),
        })
    }

    /// `connection = { path ~ "->" ~ path ~ semi }`
    pub(super) fn connection(&mut self) -> Option<Connection> {
        let start = self.pos;
        let from = self.path()?;
        self.skip();
        self.punct(b"->")?;
        self.skip();
        let to = self.path()?;
        self.skip();
        self.punct(b";")?;
        Some(Connection {
            from,
            to,
            span: self.span_from(start),
        })
    }
}
