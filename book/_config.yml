title: "bidiseg: reversed, suppressed and layered segregation"
author: bidiseg (replication of Gamble, Webb, Gray & Johnson, JFM 2026)
copyright: "2026"
only_build_toc_files: true

execute:
  execute_notebooks: cache
  timeout: 600
  allow_errors: false
  stderr_output: error

sphinx:
  config:
    # MathJax 3.2.2 is vendored in _extra/ (copied verbatim to the site root): jupyter-book adds every .js under
    # a static path to html_js_files, which would load it twice.  mathjax_path is relative to _static.
    mathjax_path: ../mathjax/tex-chtml.js
    html_extra_path: [_extra]
    # thebe is off (no live kernels offline); without sphinx_thebe its config script is not emitted twice
    # this list replaces jupyter-book's (extra_extensions below would be overridden by it): the API page's autodoc
    # and napoleon are here, with bidiseg_api (book/_ext, on the path through local_extensions)
    extensions: [sphinx_togglebutton, sphinx_copybutton, myst_nb, jupyter_book, sphinx_external_toc,
                 sphinx_design, sphinx_book_theme, sphinx_comments, sphinx.ext.autodoc, sphinx.ext.napoleon,
                 bidiseg_api]
    # the API page (api.md): NumPy docstrings, members in source order, no type hints in signatures (the
    # Parameters sections give the types, as plain text: napoleon_use_param/rtype false)
    autodoc_member_order: bysource
    autodoc_typehints: none
    napoleon_google_docstring: false
    napoleon_use_param: false
    napoleon_use_rtype: false
    napoleon_use_ivar: true
    # -n: a type written in a docstring's Attributes section ("ndarray", "list of str") is text, not a target;
    # references to the package's own (capitalised) classes stay checked.  Public docstrings name private helpers
    # (_name) and modules as literals or by their full dotted path, so every other reference must resolve.
    # (nitpick_ignore would compare tuples with YAML's lists, so every entry is a regex.)
    nitpick_ignore_regex: [["py:class", "[^A-Z].*"]]
    html_context: {default_mode: light}
    html_show_copyright: false
    nb_merge_streams: true
    nb_render_markdown_format: myst  # tables in Markdown outputs (the intro page status table)
    suppress_warnings: ["mystnb.unknown_mime_type"]
  extra_extensions: []
  local_extensions:
    bidiseg_api: _ext

html:
  favicon: favicon.png
  use_issues_button: false
  use_repository_button: false
  use_edit_page_button: false
  use_multitoc_numbering: false
  extra_footer: "Regenerated data is labelled as such on every page; it is never the paper's."

launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  colab_url: ""
  thebe: false

parse:
  myst_enable_extensions: [dollarmath, amsmath, colon_fence]
