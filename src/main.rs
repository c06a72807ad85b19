use clap::Parser;

fn main() {
    let cli = gearlube_gpu::cli::Cli::parse();
    std::process::exit(gearlube_gpu::cli::run(cli));
}
