//! `PROCESS` items of the direct parser: sections, `INITIAL`, controllers and the schedule,
//! one function per grammar rule (quoted above each).

use super::Parser;
use super::words::Word;
use crate::ast::*;

impl Parser<'_> {
    /// `process = { process_header ~ process_section* ~ kw_end }`,
    /// `process_header = { kw_process ~ ident }`
    pub(super) fn process(&mut self, start: usize) -> Option<Process> {
        self.eat(Word::Process)?;
        self.skip();
        let name = self.ident()?;
        self.skip();
        let mut sections = Vec::new();
        loop {
            let next = self.next_token();
            let Some((word, _)) = self.word_at(next) else {
                break;
            };
            self.pos = next;
            let section = match word {
                Word::Unit => ProcessSection::Unit(self.unit_section()?),
                Word::Set => ProcessSection::Set(self.section(Self::starts_spec, Self::spec)?),
                Word::Assign => {
                    ProcessSection::Assign(self.section(Self::starts_spec, Self::spec)?)
                }
                Word::Preset => {
                    ProcessSection::Preset(self.section(Self::starts_spec, Self::spec)?)
                }
                Word::SolutionParameters => {
                    ProcessSection::SolutionParameters(self.section(Self::starts_spec, Self::spec)?)
                }
                Word::Initial => ProcessSection::Initial(self.initial()?),
                Word::InitialSelector => {
                    ProcessSection::InitialSelector(self.section(Self::starts_spec, Self::spec)?)
                }
                Word::Controller => ProcessSection::Controller(self.controller()?),
                Word::Schedule => {
                    // schedule_section = { kw_schedule ~ task }
                    let start = self.pos;
                    self.eat(Word::Schedule)?;
                    self.skip();
                    let task = self.task()?;
                    ProcessSection::Schedule(Schedule {
                        task,
                        span: self.span_from(start),
                    })
                }
                _ => break,
            };
            sections.push(section);
        }
        self.skip();
        self.eat(Word::End)?;
        Some(Process {
            name,
            sections,
            span: self.span_from(start),
        })
    }

    /// `initial_section = { kw_initial ~ (steady_state | equation*) }`
    pub(super) fn initial(&mut self) -> Option<Initial> {
        let start = self.pos;
        self.eat(Word::Initial)?;
        let keyword_span = self.span_from(start);
        self.skip();
        let kind = if self.word() == Some(Word::SteadyState) {
            self.eat(Word::SteadyState)?;
            InitialKind::SteadyState
        } else {
            InitialKind::Equations(self.rep(Self::starts_equation, Self::equation)?)
        };
        Some(Initial {
            kind,
            keyword_span,
            span: self.span_from(start),
        })
    }

    // ------------------------------------------------------------ controller

    /// `controller = { controller_header ~ controller_item* ~ kw_end }`,
    /// `controller_header = { kw_controller ~ ident }`
    pub(super) fn controller(&mut self) -> Option<Controller> {
        let start = self.pos;
        self.eat(Word::Controller)?;
        self.skip();
        let name = self.ident()?;
        self.skip();
        let items = self.rep(Self::starts_controller_item, Self::controller_item)?;
        self.skip();
        self.eat(Word::End)?;
        Some(Controller {
            name,
            items,
            span: self.span_from(start),
        })
    }

    pub(super) fn starts_controller_item(&self, at: usize) -> bool {
        matches!(
            self.word_at(at),
            Some((
                Word::Sample
                    | Word::Prediction
                    | Word::Control
                    | Word::Manipulated
                    | Word::Controlled
                    | Word::Disturbance
                    | Word::Options,
                _
            ))
        )
    }

    /// `controller_item = { sample_item | prediction_item | control_item | variable_item |
    /// options_item }`
    pub(super) fn controller_item(&mut self) -> Option<ControllerItem> {
        let start = self.pos;
        let word = self.word()?;
        self.eat(word)?;
        self.skip();
        let kind = match word {
            // sample_item = { kw_sample ~ expr ~ semi } (and PREDICTION, CONTROL alike)
            Word::Sample | Word::Prediction | Word::Control => {
                let value = self.expr()?;
                self.skip();
                self.punct(b";")?;
                match word {
                    Word::Sample => ControllerItemKind::Sample(value),
                    Word::Prediction => ControllerItemKind::Prediction(value),
                    _ => ControllerItemKind::Control(value),
                }
            }
            // options_item = { kw_options ~ spec* }
            Word::Options => ControllerItemKind::Options(self.rep(Self::starts_spec, Self::spec)?),
            // variable_item = { controller_role ~ path ~ control_attr* ~ semi }
            Word::Manipulated | Word::Controlled | Word::Disturbance => {
                let role = match word {
                    Word::Manipulated => ControllerRole::Manipulated,
                    Word::Controlled => ControllerRole::Controlled,
                    _ => ControllerRole::Disturbance,
                };
                let variable = self.path()?;
                self.skip();
                let attrs = self.rep(Self::starts_control_attr, Self::control_attr)?;
                self.skip();
                self.punct(b";")?;
                ControllerItemKind::Variable {
                    role,
                    variable,
                    attrs,
                }
            }
            _ => return None,
        };
        Some(ControllerItem {
            kind,
            span: self.span_from(start),
        })
    }

    pub(super) fn starts_control_attr(&self, at: usize) -> bool {
        matches!(
            self.word_at(at),
            Some((
                Word::Target
                    | Word::Lower
                    | Word::Upper
                    | Word::Rate
                    | Word::MoveWeight
                    | Word::Weight
                    | Word::Soft,
                _
            ))
        )
    }

    /// `control_attr = { target_attr | control_attr_kw ~ expr }`,
    /// `target_attr = { kw_target ~ ident ~ ":=" ~ expr }`
    pub(super) fn control_attr(&mut self) -> Option<ControlAttr> {
        let start = self.pos;
        let word = self.word()?;
        self.eat(word)?;
        self.skip();
        let kind = if word == Word::Target {
            let name = self.ident()?;
            self.skip();
            self.punct(b":=")?;
            self.skip();
            let value = self.expr()?;
            ControlAttrKind::Target { name, value }
        } else {
            let value = self.expr()?;
            match word {
                Word::Lower => ControlAttrKind::Lower(value),
                Word::Upper => ControlAttrKind::Upper(value),
                Word::Rate => ControlAttrKind::Rate(value),
                Word::MoveWeight => ControlAttrKind::MoveWeight(value),
                Word::Weight => ControlAttrKind::Weight(value),
                Word::Soft => ControlAttrKind::Soft(value),
                _ => return None,
            }
        };
        Some(ControlAttr {
            kind,
            span: self.span_from(start),
        })
    }

    // ------------------------------------------------------------ schedule

    pub(super) fn starts_task(&self, at: usize) -> bool {
        matches!(
            self.word_at(at),
            Some((
                Word::Sequence
                    | Word::Continue
                    | Word::Reset
                    | Word::Linearise
                    | Word::Activate
                    | Word::Deactivate
                    | Word::Message
                    | Word::Stop,
                _
            ))
        )
    }

    /// `task = { sequence_task | continue_for | continue_until | reset_task | linearise_task |
    /// activate_task | deactivate_task | message_task | stop_task }`
    pub(super) fn task(&mut self) -> Option<Task> {
        let start = self.pos;
        let word = self.word()?;
        self.eat(word)?;
        let kind = match word {
            // sequence_task = { kw_sequence ~ task* ~ kw_end }
            Word::Sequence => {
                self.skip();
                let tasks = self.block(Self::starts_task, Self::task)?;
                self.skip();
                self.eat(Word::End)?;
                TaskKind::Sequence(tasks)
            }
            // continue_for = { kw_continue ~ kw_for ~ expr },
            // continue_until = { kw_continue ~ kw_until ~ cond }
            Word::Continue => {
                self.skip();
                match self.word()? {
                    Word::For => {
                        self.eat(Word::For)?;
                        self.skip();
                        TaskKind::ContinueFor(self.expr()?)
                    }
                    Word::Until => {
                        self.eat(Word::Until)?;
                        self.skip();
                        TaskKind::ContinueUntil(self.cond()?)
                    }
                    _ => return None,
                }
            }
            // reset_task = { kw_reset ~ spec* ~ kw_end }
            Word::Reset => {
                self.skip();
                let specs = self.block(Self::starts_spec, Self::spec)?;
                self.skip();
                self.eat(Word::End)?;
                TaskKind::Reset(specs)
            }
            // linearise_task = { kw_linearise ~ ident ~ lin_item* ~ kw_end }
            Word::Linearise => {
                self.skip();
                let name = self.ident()?;
                self.skip();
                let items = self.rep(Self::starts_lin_item, Self::lin_item)?;
                self.skip();
                self.eat(Word::End)?;
                TaskKind::Linearise(Linearise { name, items })
            }
            // activate_task = { kw_activate ~ ident } (and DEACTIVATE)
            Word::Activate => {
                self.skip();
                TaskKind::Activate(self.ident()?)
            }
            Word::Deactivate => {
                self.skip();
                TaskKind::Deactivate(self.ident()?)
            }
            // message_task = { kw_message ~ string }
            Word::Message => {
                self.skip();
                TaskKind::Message(self.string()?)
            }
            // stop_task = { kw_stop }
            Word::Stop => TaskKind::Stop,
            _ => return None,
        };
        Some(Task {
            kind,
            span: self.span_from(start),
        })
    }

    pub(super) fn starts_lin_item(&self, at: usize) -> bool {
        matches!(
            self.word_at(at),
            Some((Word::Inputs | Word::Outputs | Word::File, _))
        )
    }

    /// `lin_item = { lin_inputs | lin_outputs | lin_file }`: `kw_inputs ~ path_list ~ semi`,
    /// `kw_outputs ~ path_list ~ semi`, `kw_file ~ string ~ semi`;
    /// `path_list = { path ~ (',' ~ path)* }`
    pub(super) fn lin_item(&mut self) -> Option<LinItem> {
        let start = self.pos;
        let word = self.word()?;
        self.eat(word)?;
        self.skip();
        let kind = if word == Word::File {
            LinItemKind::File(self.string()?)
        } else {
            let first = self.path()?;
            let paths = self.comma_list(first, Self::path)?;
            if word == Word::Inputs {
                LinItemKind::Inputs(paths)
            } else {
                LinItemKind::Outputs(paths)
            }
        };
        self.skip();
        self.punct(b";")?;
        Some(LinItem {
            kind,
            span: self.span_from(start),
        })
    }
}
