//! Arrays of ports (`In AS ARRAY(N) OF INLET Stream`): both parsers give the same tree, spans
//! included, the direct parser takes the file, the dimensions reach the syntax tree and the
//! printer writes them back; a misplaced `ARRAY` (after the direction) is a syntax error that
//! names what was expected.

use gmpc_lang::ast::{Item, ModelSection, PortDirection};
use gmpc_lang::{FileId, parse, parse_with_pest_only};

fn corpus_file() -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus/valid/port_arrays.gpm"),
    )
    .expect("read the corpus file")
}

#[test]
fn port_array_declarations_parse_the_same_in_both_parsers() {
    let text = corpus_file();
    let fast = parse(FileId(0), &text);
    let pest = parse_with_pest_only(FileId(0), &text);
    assert!(fast.diagnostics.is_empty(), "{:#?}", fast.diagnostics);
    assert_eq!(fast.ast, pest.ast);
    assert!(
        gmpc_lang::bench_direct_only(&text).is_some(),
        "the direct parser declines"
    );
    let Some(Item::Model(mixer)) = fast.ast.items.get(1) else {
        panic!("the Mixer model second")
    };
    let ports: Vec<(String, usize, PortDirection)> = mixer
        .sections
        .iter()
        .filter_map(|s| match s {
            ModelSection::Port(p) => Some(p),
            _ => None,
        })
        .flat_map(|p| &p.items)
        .map(|d| {
            let names: Vec<&str> = d.names.iter().map(|n| n.name.as_str()).collect();
            (
                names.join(","),
                d.dims.as_ref().map_or(0, Vec::len),
                d.direction,
            )
        })
        .collect();
    assert_eq!(
        ports,
        vec![
            ("In".to_owned(), 1, PortDirection::Inlet),
            ("Out".to_owned(), 0, PortDirection::Outlet),
            ("Side,Spare".to_owned(), 2, PortDirection::Outlet),
        ]
    );
    let printed = gmpc_lang::print::print(&fast.ast);
    for fragment in [
        "In AS ARRAY(N) OF INLET Stream",
        "Side, Spare AS ARRAY(2, N) OF OUTLET Stream",
        "S(i).Out -> M.In(i);",
        "S.Out -> M.In;",
    ] {
        assert!(printed.contains(fragment), "`{fragment}` not in\n{printed}");
    }
    // The printed file parses back to the same tree (spans aside: compare the prints).
    let again = parse(FileId(0), &printed);
    assert!(again.diagnostics.is_empty());
    assert_eq!(gmpc_lang::print::print(&again.ast), printed);
}

#[test]
fn array_after_the_direction_is_a_syntax_error_in_both_parsers() {
    let text = "MODEL M\n  PORT\n    In AS INLET ARRAY(3) OF Stream\nEND\n";
    let fast = parse(FileId(0), text);
    let pest = parse_with_pest_only(FileId(0), text);
    assert_eq!(fast.diagnostics, pest.diagnostics);
    let d = fast.diagnostics.first().expect("a diagnostic");
    assert_eq!(d.code.0, "E001", "{d:#?}");
    assert_eq!(
        &text[d.primary.span.start as usize..d.primary.span.end as usize],
        "ARRAY"
    );
}
