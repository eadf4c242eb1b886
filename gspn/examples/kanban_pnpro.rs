//! Writes the Kanban net with N cards per cell as PNPRO on stdout.
fn main() {
    let n: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    match gspn::models::kanban(n) {
        Ok(net) => print!("{}", gspn::format::write(&net, gspn::format::Format::Pnpro)),
        Err(e) => eprintln!("{e}"),
    }
}
