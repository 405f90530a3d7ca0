"""Drake simulation of the point-foot biped: model, terrain geometry, whole-body QP, runs.

Importing this package does not import pydrake; the submodules that need Drake import it.
"""
