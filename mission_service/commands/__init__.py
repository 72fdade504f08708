"""One module per ``mission-service`` subcommand, each exposing ``add_parser(subparsers)``.

``add_parser`` registers the subcommand and sets ``func``: a callable taking the parsed
namespace and returning the process exit code.
"""
