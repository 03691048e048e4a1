//! The generated model of the parse benchmark (`benches/parse.rs` includes this file), shared
//! with the tests so that the benchmark input is also checked for equal trees on both parser
//! paths.

/// A model of `lines` lines: a TYPE block, declarations, then equations with the usual mix of
/// derivatives, indices, calls and operators (one statement per line).
pub fn generated_model(lines: usize) -> String {
    let mut s = String::with_capacity(lines * 48);
    s.push_str("TYPE\n  Value = 1.0 : -1E9 : 1E9 UNIT = \"1\"\nEND\nMODEL Big\n  PARAMETER\n");
    s.push_str("    k AS REAL DEFAULT 0.5\n    n AS INTEGER DEFAULT 100\n  VARIABLE\n");
    let header = 10;
    let vars = (lines - header) / 10;
    for i in 0..vars {
        s.push_str(&format!("    x{i}, y{i} AS Value\n"));
    }
    s.push_str("  EQUATION\n");
    let eqs = lines - header - vars;
    for i in 0..eqs {
        let v = i % vars.max(1);
        let w = (i * 7 + 3) % vars.max(1);
        match i % 4 {
            0 => s.push_str(&format!("    $x{v} = -k * x{v} + y{w} ;\n")),
            1 => s.push_str(&format!(
                "    y{v} = EXP(-x{w} / 2.5E2) * (x{v} - y{w})^2 ;\n"
            )),
            2 => s.push_str(&format!(
                "    z(i + 1) = SQRT(ABS(x{v})) + y{w} * 3.0 - 1 ;\n"
            )),
            _ => s.push_str(&format!("    Drum.x({v}) = Drum.y({w}) / (1 + k) ;\n")),
        }
    }
    s.push_str("END\n");
    s
}
