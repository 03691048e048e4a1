//! Parse time of a generated 100 000-line model (target: under 0.5 s in release).
//! Run: `cargo bench -p gmpc-lang --bench parse`.

use gmpc_lang::FileId;

#[path = "../tests/common/generated.rs"]
mod generated;
use generated::generated_model;

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 10)]
fn parse_100k_lines(bencher: divan::Bencher) {
    let text = generated_model(100_000);
    assert!(text.lines().count() >= 100_000);
    bencher.bench(|| {
        let parsed = gmpc_lang::parse(FileId(0), divan::black_box(&text));
        assert!(parsed.diagnostics.is_empty());
        parsed
    });
}

/// The same parse without the direct parser (the pest grammar and tree builder, as before
/// the direct parser existed), for an A/B comparison in one binary.
#[divan::bench(sample_count = 10)]
fn pest_path_100k_lines(bencher: divan::Bencher) {
    let text = generated_model(100_000);
    bencher.bench(|| {
        let parsed = gmpc_lang::parse_with_pest_only(FileId(0), divan::black_box(&text));
        assert!(parsed.diagnostics.is_empty());
        parsed
    });
}

/// The direct parser alone (no pre-scan): its share of [`parse_100k_lines`].
#[divan::bench(sample_count = 10)]
fn direct_only_100k_lines(bencher: divan::Bencher) {
    let text = generated_model(100_000);
    bencher.bench(|| {
        let items = gmpc_lang::bench_direct_only(divan::black_box(&text));
        assert_eq!(items, Some(2));
        items
    });
}

/// The pest grammar alone over the same input (no pre-scan, no tree): the floor that the
/// tree builder adds to.
#[divan::bench(sample_count = 10)]
fn grammar_only_100k_lines(bencher: divan::Bencher) {
    let text = generated_model(100_000);
    bencher.bench(|| {
        let pairs = gmpc_lang::bench_grammar_only(divan::black_box(&text));
        assert_eq!(pairs, Some(1));
        pairs
    });
}
