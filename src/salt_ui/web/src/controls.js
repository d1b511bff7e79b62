// The sidebar's tool and colour-mode buttons (used by main.js). They come from these tables, so each
// one's label, shortcut key and tooltip are written once, for its button and for the keyboard handler.
export const TOOLS = [
  { id: 'paint', label: 'Paint', key: 'P', title: 'Paint: click a point, its presegment (all frames) takes the class',
    hint: 'Click a point: its presegment takes the selected class in every frame.' },
  { id: 'lasso', label: 'Lasso', key: 'L', title: 'Lasso: drag (or click corners + Enter) to label the points inside',
    hint: 'Drag a lasso, or click corners and press Enter: visible points inside take the class.' },
  { id: 'split', label: 'Split', key: 'X', title: 'Split: lasso part of an instance to give it a new id',
    hint: 'Lasso part of an instance: it gets a new instance id.' },
  { id: 'merge', label: 'Merge', key: 'M', title: 'Merge: click an instance, then one to merge into it',
    hint: 'Click an instance, then another: the second joins the first.' },
];
export const MODES = [
  { id: 'mixed', label: 'Game', key: 'G', title: 'Labelled points in class colour, the rest by presegment' },
  { id: 'segments', label: 'Segments', key: 'S', title: 'Presegment ids' },
  { id: 'classes', label: 'Classes', key: 'C', title: 'Class colours' },
  { id: 'instances', label: 'Instances', key: 'I', title: 'Instance ids' },
];

// One button per entry, as <button data-NAME="id" title="… [K]">Label <kbd>K</kbd></button>.
export function buildButtons(container, entries, dataName, onClick) {
  for (const entry of entries) {
    const button = document.createElement('button');
    button.dataset[dataName] = entry.id;
    button.title = `${entry.title} [${entry.key}]`;
    const kbd = document.createElement('kbd');
    kbd.textContent = entry.key;
    button.append(`${entry.label} `, kbd);
    button.addEventListener('click', () => onClick(entry.id));
    container.append(button);
  }
}

// Shortcut key (lower case) -> action, for the keyboard handler.
export function shortcuts(entries, onKey) {
  return Object.fromEntries(entries.map((entry) => [entry.key.toLowerCase(), () => onKey(entry.id)]));
}
