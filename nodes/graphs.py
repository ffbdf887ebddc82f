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


def author_default_graph(stage, path: str = "/Graph", *, markers: str | None = None, correspondences: str,
                         character: str, extra_parameters=(), model_path: str = "./model.usda", random_state: int = 0,
                         latent_dim: int = 8, n_neighbors: int = 8, n_unlabeled: int = 100, max_iter: int = 250,
                         mode: str = "online", per_column_y: bool = True, source_animation: str | None = None,
                         source_parameters=()):
    """Define ``path`` as a RetargetGraph from markers (or the curves of ``source_animation``, see
    :func:`author_source`) to the character's animation; returns the graph prim."""
    graph = author_graph(stage, path)
    p = f"{path}/"
    src = author_source(stage, p, markers=markers, source_animation=source_animation,
                        source_parameters=source_parameters)
    author_node(stage, p + "Character", N.ReadCharacterParameters, rels={"animation": character},
                values={"extraParameters": list(extra_parameters)})
    author_node(stage, p + "Correspondences", N.ReadCorrespondences, rels={"correspondences": correspondences},
                connect={"markers": src["markers"], "character": "Character.character"})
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
    author_node(stage, p + "SourceMap", N.SourceMap,
                connect={"model": "Train.model", **src},
                values={"mode": mode})
    author_node(stage, p + "TargetMap", N.TargetMap, connect={"model": "Train.model", "latents": "SourceMap.latents"})
    author_node(stage, p + "WriteAnimation", N.WriteAnimation,
                connect={"animation": "TargetMap.animation", "character": "Character.character",
                         "variance": "TargetMap.variance", "stddev": "TargetMap.stddev"})
    return graph


def author_mapping_graph(stage, path: str = "/Graph", *, markers: str | None = None, character: str, model_path: str,
                         extra_parameters=(), mode: str = "online", source_animation: str | None = None,
                         source_parameters=()):
    """Define ``path`` as a RetargetGraph mapping a shot (markers or ``source_animation``) with an already trained
    model layer (no training)."""
    graph = author_graph(stage, path)
    p = f"{path}/"
    src = author_source(stage, p, markers=markers, source_animation=source_animation,
                        source_parameters=source_parameters)
    author_node(stage, p + "Character", N.ReadCharacterParameters, rels={"animation": character},
                values={"extraParameters": list(extra_parameters)})
    author_node(stage, p + "Model", N.LoadModel, values={"modelPath": model_path})
    author_node(stage, p + "SourceMap", N.SourceMap,
                connect={"model": "Model.model", **src},
                values={"mode": mode})
    author_node(stage, p + "TargetMap", N.TargetMap, connect={"model": "Model.model", "latents": "SourceMap.latents"})
    author_node(stage, p + "WriteAnimation", N.WriteAnimation,
                connect={"animation": "TargetMap.animation", "character": "Character.character",
                         "variance": "TargetMap.variance", "stddev": "TargetMap.stddev"})
    return graph
