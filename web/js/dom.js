// Small DOM helpers shared by the modules.

export const $ = (id) => document.getElementById(id);

// Replace a select's options: `values` are strings or [value, text] pairs; `selected` is a value.
export function fillSelect(select, values, selected) {
  select.replaceChildren(...values.map((entry) => {
    const [value, text] = Array.isArray(entry) ? entry : [entry, entry];
    const option = document.createElement("option");
    option.value = value;
    option.textContent = text;
    option.selected = value === selected;
    return option;
  }));
}

// An element with attributes and children: make("label", { class: "x" }, "text", child).
export function make(tag, attributes = {}, ...children) {
  const element = document.createElement(tag);
  for (const [key, value] of Object.entries(attributes)) element.setAttribute(key, value);
  element.append(...children);
  return element;
}

// A control's tooltip from the hello's field docs: every element with data-field="name" (and the
// label around it) says what the field means, its unit and its range.
export function describeFields(fields) {
  for (const element of document.querySelectorAll("[data-field]")) {
    const spec = fields && fields[element.dataset.field];
    if (!spec) continue;
    const range = spec.lo !== undefined && spec.hi !== undefined ? `; ${spec.lo} to ${spec.hi}` : "";
    const text = `${spec.doc}${spec.unit ? ` (${spec.unit})` : ""}${range}`;
    element.title = text;
    const label = element.closest("label");
    if (label) label.title = text;
  }
}
