// Overlays of the interaction layer (Fig. 5.15 3, Fig. 5.10 B): the background model Phong
// shaded, the foreground composited over it in a different shade (the foreground volume's
// raycast where it has one, else the live foreground), touch contacts as filled discs.
#pragma once

#include "ff/core/image.h"
#include "ff/interact/interaction_pipeline.h"

namespace ff::interact {

/// At ICP base resolution. `result` is what process() returned for the same frame.
void RenderInteractionOverlay(const InteractionPipeline& pipeline, const InteractionResult& result,
                              Image<Rgb8>& out);

/// Draws a filled disc (clipped to the image).
void DrawDisc(Image<Rgb8>& image, float cx, float cy, float radius, Rgb8 color);

}  // namespace ff::interact
