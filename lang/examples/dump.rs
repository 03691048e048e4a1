fn main() {
    let path = std::env::args().nth(1).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let parsed = gmpc_lang::parse(gmpc_lang::FileId(0), &text);
    for d in &parsed.diagnostics {
        let (l, c) = gmpc_lang::LineIndex::new(&text).line_col(&text, d.primary.span.start);
        println!(
            "{l}:{c} {} {} | {} | {:?}",
            d.code, d.message, d.primary.message, d.hint
        );
    }
    if std::env::args().nth(2).is_some() {
        let out = gmpc_lang::print::print(&parsed.ast);
        print!("{out}");
    }
}
