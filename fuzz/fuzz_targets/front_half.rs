//! The whole front half on one file, with the embedded stdlib available to its `USE`s:
//! parse → resolve → flatten → units → DAE lowering and structural/DOF analysis
//! (`gmpc_compiler::compile`) → the residual tape every run command builds. Any stage may
//! reject the model with diagnostics; none may panic, overflow the stack or run out of memory.
#![no_main]

use gmpc_compiler::expr::ExprId;
use gmpc_compiler::tape::Tape;
use gmpc_compiler::{Library, compile};
use gmpc_lang::{FileId, decode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = decode(FileId(0), data) else {
        return;
    };
    let lib = Library::single("fuzz.gpm", text);
    let Ok(compiled) = compile(&lib, None) else {
        return;
    };
    let dae = &compiled.dae;
    let layout = dae.slot_layout();
    let roots: Vec<ExprId> = dae.equations.iter().map(|e| e.residual).collect();
    Tape::compile(&dae.arena, &roots, &layout).expect("a compiled DAE's residuals make a tape");
});
