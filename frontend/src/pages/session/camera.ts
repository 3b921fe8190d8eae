import { el } from "../../components/dom";

/** The goalkeeper's camera: the latest frame with the detected ball's bearing drawn over it. */
export class CameraPanel {
  readonly element: HTMLElement;
  private readonly image = el("img", { id: "camera", alt: "goalkeeper camera", width: "320", height: "240" });
  private readonly overlay = el("canvas", { id: "camera-overlay", width: "320", height: "240" });

  constructor() {
    this.element = el(
      "div",
      { class: "camera" },
      el("h3", {}, "Camera (detected ball and θ_b)"),
      el("div", { class: "camera-stack" }, this.image, this.overlay),
    );
  }

  frame(jpegBase64: string, thetaB: number, visible: boolean): void {
    this.image.src = `data:image/jpeg;base64,${jpegBase64}`;
    this.image.dataset.frames = String(Number(this.image.dataset.frames ?? "0") + 1);
    drawBallMarker(this.overlay, thetaB, visible);
  }
}

/** The detected ball's bearing on the frame: the column the detector found, and θ_b in degrees. The camera
 * is the simulator's (plants/_camera.py): 90° horizontal field of view. */
function drawBallMarker(canvas: HTMLCanvasElement, thetaB: number, visible: boolean): void {
  const ctx = canvas.getContext("2d");
  if (!ctx) return;
  const w = canvas.width;
  const h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  const focal = w / 2 / Math.tan(Math.PI / 4);
  const u = w / 2 + focal * Math.tan(thetaB);
  ctx.strokeStyle = visible ? "#ffd400" : "#ff4040";
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.moveTo(u, 0);
  ctx.lineTo(u, h);
  ctx.stroke();
  ctx.beginPath();
  ctx.arc(u, h / 2 + 4, 9, 0, 2 * Math.PI);
  ctx.stroke();
  ctx.fillStyle = "#ffffff";
  ctx.font = "14px system-ui";
  ctx.fillText(`θ_b = ${((thetaB * 180) / Math.PI).toFixed(1)}°${visible ? "" : " (not seen)"}`, 8, 18);
}
