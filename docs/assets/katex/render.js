// Typeset the math that pymdownx.arithmatex (generic mode) leaves as \( \) and \[ \] in
// <span class="arithmatex"> / <div class="arithmatex">, with the KaTeX served beside this file.
function aphiRenderMath(root) {
  root.querySelectorAll(".arithmatex").forEach((el) => {
    renderMathInElement(el, {
      delimiters: [
        { left: "\\[", right: "\\]", display: true },
        { left: "\\(", right: "\\)", display: false },
      ],
      throwOnError: false,
    });
  });
}
if (typeof document$ !== "undefined") {
  document$.subscribe(({ body }) => aphiRenderMath(body));
} else {
  document.addEventListener("DOMContentLoaded", () => aphiRenderMath(document.body));
}
