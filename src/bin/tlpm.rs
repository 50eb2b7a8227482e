//! `tlpm`: see `tlpm --help` and `docs/cli.md`. `tlpm serve …` runs the server
//! (the same as `tlpm-server …`), so that `tlpm demo` and `tlpm bench` can start one from this
//! executable alone.

fn main() {
    std::process::exit(tlpm::cli::main_with_args(std::env::args_os()));
}
