"""The one error type for a parameter value the product cannot use (every layer raises it)."""


class ParameterError(ValueError):
    """A parameter value that the model cannot use. The message names the parameter."""
