//! `tlpm`: see `tlpm --help` and `shared/docs/cli-contract.md`.

fn main() {
    std::process::exit(tlpm_client::cli::main_with_args(std::env::args_os()));
}
