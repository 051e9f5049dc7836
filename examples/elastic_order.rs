//! Prints the recommended elastic order of the piloted Sim (`xflex::rt::order`); `--json` for
//! the full report. Until the lead wires `xflex model order`, run it as
//! `cargo run --release --example elastic_order [-- --json]`.
fn main() -> anyhow::Result<()> {
    let json = std::env::args().any(|a| a == "--json");
    print!("{}", xflex::rt::order::order_command(json)?);
    Ok(())
}
