"""The social-context backends, one module each, built by name through :mod:`g2nav_safe.social.registry`.

* :mod:`~g2nav_safe.social.backends.embedded`: the embedded geometric reasoner (no model; core);
* ``openai_backend``: any OpenAI-compatible server (extra ``vlm``);
* ``ollama``: the native Ollama API (extra ``vlm``).

Nothing is imported here, so a missing optional dependency shows only when its backend is built.
"""
