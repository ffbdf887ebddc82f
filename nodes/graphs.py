"""Author the standard retarget graph (one node per step) on a stage."""

from __future__ import annotations

from usdretarget.graph.usd_graph import author_graph, author_node
import usdretarget_nodes as N


def author_source(stage, prefix: str, *, markers: str | None = None, source_animation: str | None = None,
                  source_parameters=()) -> dict[str, str]:
    """Author the graph's source reader under ``prefix``: ReadMarkers -> StabilizeHead for a marker set
    (``markers``), or ReadSourceParameters for a SkelAnimation (``source_animation``, plus the float attributes
    ``source_parameters`` on it). Returns the connections {"markers": ..., "transforms": ...} for the nodes that
    consume the source (no "transforms" for an animation source)."""
    if (markers is None) == (source_animation is None):
        raise ValueError("give exactly one of markers= (a marker set) and source_animation= (a SkelAnimation)")
    if source_animation is not None:
        author_node(stage, prefix + "ReadSource", N.ReadSourceParameters, rels={"animation": source_animation},
                    values={"extraParameters": list(source_parameters)})
        return {"markers": "ReadSource.source"}
    author_node(stage, prefix + "ReadMarkers", N.ReadMarkers, rels={"markers": markers})
    author_node(stage, prefix + "Stabilize", N.StabilizeHead, connect={"markers": "ReadMarkers.markers"})
    return {"markers": "Stabilize.markers", "transforms": "Stabilize.transforms"}


def author_inputs(stage, prefix: str, *, character: str, extra_parameters=(), correspondences: str | None = None,
                  **source) -> dict[str, str]:
    """Author the readers every graph starts with under ``prefix``: the source (:func:`author_source`, keywords
    ``markers`` / ``source_animation`` / ``source_parameters``), the character's parameters and, when
    ``correspondences`` is given, the training data. Returns the source connections."""
    src = author_source(stage, prefix, **source)
    author_node(stage, prefix + "Character", N.ReadCharacterParameters, rels={"animation": character},
                values={"extraParameters": list(extra_parameters)})
    if correspondences is not None:
        author_node(stage, prefix + "Correspondences", N.ReadCorrespondences, rels={"correspondences": correspondences},
                    connect={"markers": src["markers"], "character": "Character.character"})
    return src


def author_outputs(stage, prefix: str, *, model: str, src: dict[str, str], mode: str,
                   source_map=None, target_map=None) -> None:
    """Author the mapping tail under ``prefix``: source map → target map → write animation, fed by the model
    output ``model`` (e.g. ``"Train.model"``); ``source_map``/``target_map`` are the family's node types (default:
    the shared GPLVM's SourceMap/TargetMap)."""
    author_node(stage, prefix + "SourceMap", source_map or N.SourceMap, connect={"model": model, **src},
                values={"mode": mode})
    author_node(stage, prefix + "TargetMap", target_map or N.TargetMap,
                connect={"model": model, "latents": "SourceMap.latents"})
    author_node(stage, prefix + "WriteAnimation", N.WriteAnimation,
                connect={"animation": "TargetMap.animation", "character": "Character.character",
                         "variance": "TargetMap.variance", "stddev": "TargetMap.stddev"})


def author_default_graph(stage, path: str = "/Graph", *, markers: str | None = None, correspondences: str,
                         character: str, extra_parameters=(), model_path: str = "./model.usda", random_state: int = 0,
                         latent_dim: int = 8, n_neighbors: int = 8, n_unlabeled: int = 100, max_iter: int = 250,
                         mode: str = "online", per_column_y: bool = True, source_animation: str | None = None,
                         source_parameters=()):
    """Define ``path`` as a RetargetGraph from markers (or the curves of ``source_animation``, see
    :func:`author_source`) to the character's animation; returns the graph prim."""
    graph = author_graph(stage, path)
    p = f"{path}/"
    src = author_inputs(stage, p, character=character, extra_parameters=extra_parameters,
                        correspondences=correspondences, markers=markers, source_animation=source_animation,
                        source_parameters=source_parameters)
    author_node(stage, p + "Normalize", N.Normalize, connect={"training": "Correspondences.training"},
                values={"perColumnY": per_column_y})
    author_node(stage, p + "Prior", N.BuildLLEPrior, connect={"normalized": "Normalize.normalized"},
                values={"nNeighbors": n_neighbors, "nUnlabeled": n_unlabeled, "randomState": random_state})
    author_node(stage, p + "Align", N.AlignInit, connect={"prior": "Prior.prior"},
                values={"latentDim": latent_dim, "randomState": random_state})
    author_node(stage, p + "Train", N.TrainSGPLVM,
                connect={"selection": "Prior.selection", "prior": "Prior.prior", "latents": "Align.latents",
                         "normalizerX": "Normalize.normalizerX", "normalizerY": "Normalize.normalizerY"},
                values={"maxIter": max_iter, "modelPath": model_path})
    author_outputs(stage, p, model="Train.model", src=src, mode=mode)
    return graph


def author_mapping_graph(stage, path: str = "/Graph", *, markers: str | None = None, character: str, model_path: str,
                         extra_parameters=(), mode: str = "online", source_animation: str | None = None,
                         source_parameters=()):
    """Define ``path`` as a RetargetGraph mapping a shot (markers or ``source_animation``) with an already trained
    model layer (no training)."""
    graph = author_graph(stage, path)
    p = f"{path}/"
    src = author_inputs(stage, p, character=character, extra_parameters=extra_parameters, markers=markers,
                        source_animation=source_animation, source_parameters=source_parameters)
    author_node(stage, p + "Model", N.LoadModel, values={"modelPath": model_path})
    author_outputs(stage, p, model="Model.model", src=src, mode=mode)
    return graph
