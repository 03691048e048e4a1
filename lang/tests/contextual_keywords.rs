//! Contextual keywords (`Inlet`, `Outlet`, `Flow`, `Rate`, `Default`, `Lower`, `Target`, …) are
//! names except where the grammar asks for them, in both parsers (same tree, spans included, and
//! the direct parser takes the file); where a name and the keyword could meet (`x AS T` then a
//! declaration named `Lower`, an attribute `LOWER` with a value) the choice is the grammar's; and
//! the words that stay reserved are refused with a message that names the word, says what it
//! does and hints at a rename (snapshots of the rendered diagnostics).

use gmpc_lang::ast::{AttrKind, Item, ModelSection};
use gmpc_lang::{Diagnostic, FileId, parse, parse_with_pest_only};

/// Parses `text` with both parsers; asserts no diagnostics, equal trees, and that the direct
/// parser took the file.
fn parse_both(text: &str) -> gmpc_lang::ast::File {
    let fast = parse(FileId(0), text);
    let pest = parse_with_pest_only(FileId(0), text);
    assert!(fast.diagnostics.is_empty(), "{:#?}", fast.diagnostics);
    assert_eq!(
        fast.ast, pest.ast,
        "the parsers give different trees\n{text}"
    );
    assert!(
        gmpc_lang::bench_direct_only(text).is_some(),
        "the direct parser declines\n{text}"
    );
    fast.ast
}

/// The variable declarations of the first model: (names, number of attributes).
fn var_decls(file: &gmpc_lang::ast::File) -> Vec<(Vec<String>, usize)> {
    let Some(Item::Model(m)) = file.items.first() else {
        panic!("a model first")
    };
    m.sections
        .iter()
        .filter_map(|s| match s {
            ModelSection::Variable(v) => Some(v),
            _ => None,
        })
        .flat_map(|v| &v.items)
        .map(|d| {
            let names = d.names.iter().map(|n| n.name.clone()).collect();
            (names, d.attrs.len())
        })
        .collect()
}

#[test]
fn an_attribute_keyword_without_a_value_starts_the_next_declaration() {
    let text = "MODEL M
  VARIABLE
    x AS T
    Lower AS T
    y AS T LOWER 0 Upper, Default AS T DEFAULT -1
    Rate AS Rate DEFAULT Rate UPPER Upper
    z AS Lower ;
    Default AS T
END";
    let file = parse_both(text);
    let strings = |v: &[&str]| v.iter().map(ToString::to_string).collect::<Vec<_>>();
    assert_eq!(
        var_decls(&file),
        vec![
            (strings(&["x"]), 0),
            (strings(&["Lower"]), 0),
            (strings(&["y"]), 1),
            (strings(&["Upper", "Default"]), 1),
            (strings(&["Rate"]), 2),
            (strings(&["z"]), 0),
            (strings(&["Default"]), 0),
        ]
    );
    // `DEFAULT Rate`: the attribute's value is the name `Rate`.
    let Some(Item::Model(m)) = file.items.first() else {
        panic!("a model")
    };
    let ModelSection::Variable(v) = &m.sections[0] else {
        panic!("variables")
    };
    assert!(matches!(&v.items[4].attrs[0].kind, AttrKind::Default(e)
        if gmpc_lang::print::print_expr(e) == "Rate"));
}

#[test]
fn contextual_keywords_work_as_names_in_every_position() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/corpus/valid/contextual_keywords.gpm"),
    )
    .expect("read the corpus file");
    let file = parse_both(&text);
    let printed = gmpc_lang::print::print(&file);
    for fragment in [
        "PORT_TYPE Stream",
        "Inlet AS INLET Stream",
        "Outlet AS OUTLET Stream",
        "Outlet.Flow = Inlet.Flow - Rate;",
        "FOR i := 1 TO 3 STEP Step DO",
        "MANIPULATED Plant.Inlet(1).Rate LOWER Lower RATE Rate WEIGHT 1 MOVE_WEIGHT Weight;",
        "TARGET Target := 0.5 SOFT Soft",
        "LINEARISE File",
        "INPUTS Inputs, Plant.Inlet(1).Rate;",
    ] {
        assert!(printed.contains(fragment), "`{fragment}` not in\n{printed}");
    }
    // Any letter case, as names and as keywords.
    parse_both(&text.replace("Outlet", "OUTLET").replace("Rate", "rate"));
}

/// The rendered diagnostics of `text`: code, the text they point at, message, label, hint.
fn rendered(text: &str) -> String {
    let fast = parse(FileId(0), text);
    let pest = parse_with_pest_only(FileId(0), text);
    assert_eq!(fast.diagnostics, pest.diagnostics, "the parsers disagree");
    fast.diagnostics
        .iter()
        .map(|d: &Diagnostic| {
            let at = &text[d.primary.span.start as usize..d.primary.span.end as usize];
            format!(
                "{} at `{at}`: {}\n  label: {}\n  hint: {}",
                d.code.0,
                d.message,
                d.primary.message,
                d.hint.as_deref().unwrap_or("-")
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_reserved_word_as_a_name_names_the_word_its_role_and_a_rename() {
    insta::assert_snapshot!(
        rendered("MODEL M\n  VARIABLE\n    Sigma AS Flow\nEND\n"),
        @r"
    E005 at `Sigma`: `Sigma` is a keyword and cannot be used as a name
      label: `SIGMA` is a reduction (`SIGMA(e)`, `PRODUCT(e)`)
      hint: `SIGMA` is reserved in any letter case; rename it, e.g. `Sigma_1` (the contextual keywords, such as Inlet, Outlet, Default, Lower, Rate, Target, Flow, Sample, Control or Product, can be names)
    "
    );
    insta::assert_snapshot!(
        rendered("MODEL M\n  EQUATION\n    Time.F = 1 ;\nEND\n"),
        @r"
    E005 at `Time`: `Time` is a keyword and cannot be used as a name
      label: `TIME` is a value
      hint: `TIME` is reserved in any letter case; rename it, e.g. `Time_1` (the contextual keywords, such as Inlet, Outlet, Default, Lower, Rate, Target, Flow, Sample, Control or Product, can be names)
    "
    );
    insta::assert_snapshot!(
        rendered("MODEL M\n  PORT\n    Prediction AS OUTLET S\nEND\n"),
        @r"
    E005 at `Prediction`: `Prediction` is a keyword and cannot be used as a name
      label: `PREDICTION` starts a CONTROLLER item
      hint: `PREDICTION` is reserved in any letter case; rename it, e.g. `Prediction_1` (the contextual keywords, such as Inlet, Outlet, Default, Lower, Rate, Target, Flow, Sample, Control or Product, can be names)
    "
    );
    insta::assert_snapshot!(
        rendered("MODEL M\n  VARIABLE\n    Save AS Flow\nEND\n"),
        @r"
    E015 at `Save`: `SAVE` is reserved for a later version of the language
      label: not supported in v1
      hint: deferred keywords cannot be used, not even as names; rename it, e.g. `Save_1`
    "
    );
}

#[test]
fn an_array_named_product_is_refused_because_its_elements_would_read_as_the_reduction() {
    insta::assert_snapshot!(
        rendered("MODEL M\n  UNIT\n    Product AS ARRAY(2) OF Tank\n  PORT\n    In, product AS ARRAY(3) OF INLET S\nEND\n"),
        @r"
    E005 at `Product`: an array cannot be named `Product`
      label: `Product(…)` in an expression is the PRODUCT reduction
      hint: rename the array, e.g. `Products`; a scalar (a unit, port or variable) may be named `Product`
    E005 at `product`: an array cannot be named `product`
      label: `product(…)` in an expression is the PRODUCT reduction
      hint: rename the array, e.g. `products`; a scalar (a unit, port or variable) may be named `product`
    "
    );
}

/// The controller items of the first controller: `S` a SAMPLE, `C` a CONTROL, `O<n>` OPTIONS
/// with n specifications, `V` a variable.
fn controller_items(file: &gmpc_lang::ast::File) -> String {
    use gmpc_lang::ast::{ControllerItemKind, ProcessSection};
    let process = file
        .items
        .iter()
        .find_map(|i| match i {
            Item::Process(p) => Some(p),
            _ => None,
        })
        .expect("a process");
    let controller = process
        .sections
        .iter()
        .find_map(|s| match s {
            ProcessSection::Controller(c) => Some(c),
            _ => None,
        })
        .expect("a controller");
    controller
        .items
        .iter()
        .map(|item| match &item.kind {
            ControllerItemKind::Sample(_) => "S".to_owned(),
            ControllerItemKind::Control(_) => "C".to_owned(),
            ControllerItemKind::Options(specs) => format!("O{}", specs.len()),
            ControllerItemKind::Variable { .. } => "V".to_owned(),
            ControllerItemKind::Prediction(_) => "P".to_owned(),
        })
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn sample_control_and_product_are_keywords_only_in_their_place() {
    // After OPTIONS, `Sample := 3 ;` is a specification (a path then `:=`), `SAMPLE 1 ;` the
    // next item; the same for CONTROL, in any letter case.
    let text = "PROCESS P\n  CONTROLLER C\n    OPTIONS Sample := 3 ; control(1) := 4 ;\n    \
                SAMPLE 1 ;\n    CONTROL (2) ;\n    OPTIONS Sample.Rate := 5 ;\n    sample 0.5 ;\n    \
                OPTIONS CONTROL := 1 ;\n    Control - 1 ;\n  END\nEND\n";
    assert_eq!(controller_items(&parse_both(text)), "O2 S C O1 S O1 C");
    // `PRODUCT` followed by `(` is the reduction, even with a comment between; elsewhere a name.
    let text = "MODEL M\n  EQUATION\n    Product.F = PRODUCT(x) + product {c} (y) + Product ;\n    \
                $Product = Product(z) * R.Product ;\nEND\n";
    let file = parse_both(text);
    let printed = gmpc_lang::print::print(&file);
    for fragment in [
        "Product.F = PRODUCT(x) + PRODUCT(y) + Product;",
        "$Product = PRODUCT(z) * R.Product;",
    ] {
        assert!(printed.contains(fragment), "`{fragment}` not in\n{printed}");
    }
    // In a path that is no operand (a SET target, a connection) `Product(1)` is a path (the
    // flattener reports the index on a scalar); a loop index may be named Product.
    let text = "MODEL M\n  SET Product(1) := 2 ; product.k := PRODUCT(k) ;\n  EQUATION\n    \
                FOR Product := 1 TO 2 DO x(Product) = 1 ; END\n  TOPOLOGY\n    \
                Product.Out -> Product(2).In ;\nEND\n";
    let printed = gmpc_lang::print::print(&parse_both(text));
    for fragment in [
        "Product(1) := 2;",
        "product.k := PRODUCT(k);",
        "FOR Product := 1 TO 2 DO",
        "Product.Out -> Product(2).In;",
    ] {
        assert!(printed.contains(fragment), "`{fragment}` not in\n{printed}");
    }
    // TIME stays reserved: `Time` alone would be the built-in time.
    let parsed = parse(FileId(0), "MODEL M\n  VARIABLE\n    time AS T\nEND\n");
    assert_eq!(parsed.diagnostics.len(), 1);
    assert_eq!(parsed.diagnostics[0].code.0, "E005");
}
