//! `mill-host`: see `mill-host --help`.

fn main() {
    std::process::exit(host::cli::main());
}
